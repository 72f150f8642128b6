"""planner_core.covariance_exact and the 'cover' / exact_depth options of the covariance space."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner_core.covariance_exact import Anchor, reachable_states
from planner_core.covariance_space import CovarianceSpace, CovarianceSpaceConfig
from planner_core.errors import PlannerConfigError
from planner_core.kalman import covariance_update


def _anchor(n, n_w=5, seed=0):
    rng = np.random.default_rng(seed)
    q = []
    for _ in range(n_w):
        a = rng.standard_normal((n, n))
        q.append(0.01 * (a @ a.T + 0.1 * np.eye(n)))
    vis = np.ones(n_w, dtype=bool)
    vis[2] = False
    q = np.array(q)
    q[2] = np.nan
    return Anchor(np.eye(n), q, vis)


@pytest.mark.parametrize("n", [2, 3])
def test_reachable_states_are_the_kf_posteriors(n):
    an = _anchor(n)
    mats, depth, nxt = reachable_states(an, 2)
    vis = np.flatnonzero(an.visible)
    v = vis.size
    assert len(mats) == 1 + v + v * (v + 1) // 2 and depth.tolist()[:1 + v] == [0] + [1] * v
    np.testing.assert_allclose(mats[0], an.prior)
    for r, w in enumerate(vis):
        one = covariance_update(an.prior, an.q[w])
        np.testing.assert_allclose(mats[1 + r], one, rtol=1e-10, atol=1e-15)
        assert nxt[0, w] == 1 + r
        for r2, w2 in enumerate(vis):
            two = covariance_update(one, an.q[w2])
            np.testing.assert_allclose(mats[nxt[1 + r, w2]], two, rtol=1e-9, atol=1e-15)
            assert nxt[1 + r, w2] == nxt[1 + r2, w]       # the KF update commutes
    # a pose without a measurement keeps every state; depth-2 states have no exact successor
    assert np.all(nxt[:, 2] == np.arange(len(mats)))
    assert np.all(nxt[depth == 2][:, vis] == -1)
    assert len(reachable_states(an, 1)[0]) == 1 + v and len(reachable_states(an, 0)[0]) == 1


def test_anchor_and_depth_are_validated():
    with pytest.raises(PlannerConfigError, match="anchor.prior"):
        Anchor(np.ones((2, 2)), np.zeros((1, 2, 2)), np.ones(1, dtype=bool))
    with pytest.raises(PlannerConfigError, match="anchor.q"):
        Anchor(np.eye(2), np.full((1, 2, 2), np.nan), np.ones(1, dtype=bool))
    with pytest.raises(PlannerConfigError, match="exact_depth"):
        reachable_states(_anchor(2), 3)
    with pytest.raises(PlannerConfigError, match="exact_depth"):
        CovarianceSpaceConfig(6, 3, 10, 9.0, 3.0, 1.0, n=3, exact_depth=3)
    with pytest.raises(PlannerConfigError, match="exact_depth"):
        CovarianceSpace(CovarianceSpaceConfig(6, 3, 10, 9.0, 3.0, 1.0, n=3, exact_depth=1))
    with pytest.raises(PlannerConfigError, match="rounding"):
        CovarianceSpaceConfig(6, 3, 10, 9.0, 3.0, 1.0, rounding="up")


@pytest.mark.parametrize("n", [2, 3])
def test_exact_states_are_appended_after_the_grid(n):
    an = _anchor(n)
    grid = CovarianceSpace(CovarianceSpaceConfig(6, 3, 10, 9.0, 3.0, 1.0, n=n))
    cs = CovarianceSpace(CovarianceSpaceConfig(6, 3, 10, 9.0, 3.0, 1.0, n=n, exact_depth=1), an)
    v = int(an.visible.sum())
    assert cs.n_grid == grid.size and cs.size == grid.size + 1 + v
    np.testing.assert_array_equal(cs.matrices[:grid.size], grid.matrices)
    assert cs.project(an.prior) == cs.n_grid                   # the prior is its own state
    assert grid.project(an.prior) != cs.n_grid
    assert np.all(cs.lambda_index[cs.n_grid:] == -1)
    assert cs.exact_depth[cs.n_grid:].tolist() == [0] + [1] * v
    # exact successors: prior -> one-view states; depth-1 states round into the grid (-1)
    assert np.all(cs.exact_next[0, an.visible] >= cs.n_grid)
    assert np.all(cs.exact_next[1:][:, an.visible] == -1)


def test_exact_posteriors_below_the_tolerance_lead_to_the_zero_state():
    an = _anchor(2)
    # a large tolerance: every one-view posterior is below min(L) / 2
    cs = CovarianceSpace(CovarianceSpaceConfig(2, 3, 10, 0.1, 3.0, 1.0, n=2, exact_depth=1), an)
    assert cs.zero_tolerance > 0.3
    assert np.all(cs.exact_next[0, an.visible] == 0)


def _spd(rng, n):
    a = rng.standard_normal((n, n))
    w = np.exp(rng.uniform(-9, 0, size=n))
    qm, _ = np.linalg.qr(a)
    return (qm * w) @ qm.T


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.sampled_from([2, 3]),
       rule=st.sampled_from(["area", "uniform"]))
def test_cover_rounding_covers_and_is_the_smallest_ratio(seed, n, rule):
    rng = np.random.default_rng(seed)
    cs = CovarianceSpace(CovarianceSpaceConfig(8, 6, 30, 9.0, 8.0, 1.0, n=n, rounding="cover",
                                               direction_rule=rule, seed=1))
    s = _spd(rng, n)
    c = cs.project(s)
    lam_max = np.linalg.eigvalsh(s)[-1]
    if lam_max < cs.zero_tolerance:
        assert c == 0
        return
    m = cs.matrices[c]
    assert np.linalg.eigvalsh(m - s)[0] >= -1e-9 * cs.lambdas[-1]          # covers
    i, j, k = cs.lambda_index[c], cs.alpha_index[c], cs.direction_index[c]
    assert cs.lambdas[i] >= lam_max * (1 - 1e-12)                           # smallest level
    assert i == 0 or cs.lambdas[i - 1] < lam_max
    if j > 0:                                   # the next smaller ratio does not cover
        u = cs.directions[i][k]
        smaller = cs.lambdas[i] * (np.outer(u, u) + cs.alphas[j - 1] * (np.eye(n) - np.outer(u, u)))
        assert np.linalg.eigvalsh(smaller - s)[0] < 1e-9 * cs.lambdas[-1]


def test_cover_keeps_the_current_state_when_the_grid_has_no_smaller_trace():
    """Local DP transitions under 'cover' never increase the trace (acyclic graph)."""
    from planner_core.local_dp import LocalProblem, transition_tables, _component_levels
    from planner_core.pose_spaces import hemispherical_shells
    from planner_core.stereo import StereoCamera
    ps = hemispherical_shells(np.zeros(3), 20, np.array([20.0, 40.0]), 0)
    cs = CovarianceSpace(CovarianceSpaceConfig(6, 3, 30, 9.0, 3.0, 1.0, n=3, rounding="cover"))
    prob = LocalProblem(ps, cs, StereoCamera.from_fov(), prior_cov=np.eye(3))
    nc, _ = transition_tables(prob)
    tr = cs.traces
    moved = nc != np.arange(cs.size)[:, None]
    moved &= (cs.canonical == np.arange(cs.size))[:, None]   # not the unreachable lambda*I twins
    assert moved.any() and np.all(tr[nc][moved] < tr[np.nonzero(moved)[0]])
    assert not any(cyc for _, cyc in _component_levels(nc))
