"""planner_core.belief_fidelity: believed vs exact KF covariance along executed sequences."""
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner_core.belief_fidelity import belief_trace, local_fidelity, summarize, \
    trajectory_fidelity
from planner_core.covariance_space import Anchor, CovarianceSpace, CovarianceSpaceConfig
from planner_core.errors import PlannerConfigError
from planner_core.kalman import covariance_update
from planner_core.local_dp import LocalProblem, measurement_table, solve_local
from planner_core.pose_spaces import hemispherical_shells, polar_grid
from planner_core.stereo import P_R1, P_R2, StereoCamera

CAM3 = StereoCamera.from_fov(1024, 1024, 70.0)
CAM2 = StereoCamera.from_fov(54, 43, 55.0, baseline=0.12)


def _problem(n, **cov):
    """A small §VI-A-like (n = 3) or §VII-like (n = 2) problem with covariance options."""
    if n == 3:
        ps = hemispherical_shells(np.zeros(3), 30, np.array([20.0, 30.0, 40.0]), 0)
        prior, cam, pix, lam, mean = np.eye(3), CAM3, P_R1, 1.0, None
        cfg = dict(n_l=6, n_a=3, n_t=40, kappa_l=9.0, kappa_a=3.0)
    else:
        ps = polar_grid(np.zeros(2), 0.3, 0.5, 3, 30.0, "circle", camera_height=0.3)
        prior, cam, pix, lam, mean = 0.01 * np.eye(2), CAM2, P_R2, 0.05, np.array([0, 0, 0.2])
        cfg = dict(n_l=10, n_a=3, n_t=24, kappa_l=10.0, kappa_a=7.0)
    cfg.update(cov)
    depth = cfg.pop("exact_depth", 0)
    probe = LocalProblem(ps, CovarianceSpace(CovarianceSpaceConfig(1, 1, 1, 1.0, 1.0, 1.0, n=n)),
                         cam, pix, prior, 0.001, 0.99, prior_mean=mean)
    q, vis = measurement_table(probe)
    space = CovarianceSpace(CovarianceSpaceConfig(lambda_max=lam, n=n, exact_depth=depth, **cfg),
                            Anchor(prior, q, vis))
    return replace(probe, cov_space=space)


@pytest.fixture(scope="module", params=[2, 3])
def exact2(request):
    """A space whose first two observations are exact states."""
    return solve_local(_problem(request.param, exact_depth=2, rounding="cover"))


def test_exact_states_are_faithful_for_their_depth(exact2):
    sol = exact2
    prior = np.array(sol.cov_space.matrices[sol.prior_index])
    vis = np.flatnonzero(sol.visible)
    tr = belief_trace(sol, [vis[0], vis[3]], sigma0=prior)
    assert tr.states.size == 2
    assert np.all((tr.states >= sol.cov_space.n_grid) | (tr.states == 0))
    np.testing.assert_allclose(tr.lambda_ratio, 1.0, rtol=1e-9)
    np.testing.assert_allclose(tr.trace_ratio, 1.0, rtol=1e-9)
    # the exact chain is the KF from the prior
    want = covariance_update(covariance_update(prior, sol.q[vis[0]]), sol.q[vis[3]])
    np.testing.assert_allclose(tr.exact[-1], want, rtol=1e-12)


def test_paper_space_is_not_faithful_for_stereo_cigars():
    sol = solve_local(_problem(3))
    vis = np.flatnonzero(sol.visible)
    summ, _ = local_fidelity(sol, sigma0=np.eye(3))
    # the paper's A = {0.135, 0.37, 1} cannot hold a 1e-3 cigar: the belief is off by > 2x
    assert summ.steps > 0 and summ.worst_factor > 2.0
    tr = belief_trace(sol, [vis[0]], sigma0=np.eye(3))
    # linear rounding rounds lambda down: the DP believes some rollouts finished too early
    assert summ.zero_early > 0 and summ.lambda_min < 0.5
    # the smallest ratio of A is 0.135: the cigar's minor variances are rounded up > 10x
    assert np.linalg.eigvalsh(tr.believed[0])[0] > 10 * np.linalg.eigvalsh(tr.exact[0])[0]


def test_zero_state_ratio_is_one_inside_and_tau_over_lambda_outside():
    sol = solve_local(_problem(3, rounding="log"))         # strong views: reaches zero early
    cs = sol.cov_space
    tau = cs.zero_tolerance
    vis = np.flatnonzero(sol.visible)
    # cycle through the views, closest first, until the believed state is the zero state
    order = vis[np.argsort(np.trace(sol.q[vis], axis1=1, axis2=2))]
    tr = belief_trace(sol, np.tile(order, 3), sigma0=np.array(cs.matrices[sol.prior_index]))
    at_zero = tr.states == 0
    lam = np.linalg.eigvalsh(tr.exact)[:, -1]
    inside = at_zero & (lam < tau)
    outside = at_zero & (lam >= tau)
    assert inside.any()
    np.testing.assert_allclose(tr.lambda_ratio[inside], 1.0)
    np.testing.assert_allclose(tr.lambda_ratio[outside], tau / lam[outside])
    assert summarize([tr]).zero_early == int(outside.sum())


@settings(max_examples=25, deadline=None)
@given(seq=st.lists(st.integers(0, 29), min_size=1, max_size=8))
def test_cover_rounding_is_never_optimistic(seq):
    """With 'cover' rounding the believed state covers the exact KF covariance (ratio >= 1)."""
    sol = _cover3()
    prior = np.array(sol.cov_space.matrices[sol.prior_index])
    tr = belief_trace(sol, seq, sigma0=prior)
    if tr.states.size:
        nz = tr.states != 0
        assert np.all(tr.lambda_ratio[nz] >= 1.0 - 1e-9)
        assert np.all(tr.trace_ratio[nz] >= 1.0 - 1e-9)
        # believed - exact is positive semi-definite, not only the ratios
        d = tr.believed[nz] - tr.exact[nz]
        assert np.all(np.linalg.eigvalsh(d)[:, 0] >= -1e-9 * np.abs(tr.believed[nz]).max())
        # the zero state is only reached once the exact filter is below the tolerance (with
    # weak views the believed chain may also stay at a level forever: rounding up absorbs
    # gains smaller than the level spacing)
        lam = np.linalg.eigvalsh(tr.exact)[:, -1]
        assert np.all(lam[~nz] < sol.cov_space.zero_tolerance * (1 + 1e-9))


_CACHE = {}


def _cover3():
    if "c" not in _CACHE:
        _CACHE["c"] = solve_local(_problem(3, rounding="cover", direction_rule="uniform"))
    return _CACHE["c"]


def test_trajectory_fidelity_pools_landmarks_and_rejects_foreign_waypoints(exact2):
    sol = exact2
    off = np.zeros(sol.pose_space.d)
    off[0] = 100.0
    other = replace(sol, pose_space=sol.pose_space.translated(off))
    vis = np.flatnonzero(sol.visible)
    wp = np.concatenate([sol.pose_space.positions[[vis[0], vis[0], vis[5]]],
                         other.pose_space.positions[[vis[1], vis[2]]]])
    tg = np.array([-1, 0, 0, 1, 1])
    ob = np.array([False, True, True, True, True])
    summ, traces = trajectory_fidelity([sol, other], wp, tg, ob)
    assert summ.steps == 4 and [t.poses.tolist() for t in traces] == [[vis[0], vis[5]],
                                                                        [vis[1], vis[2]]]
    with pytest.raises(PlannerConfigError, match="trajectory"):
        trajectory_fidelity([sol, other], wp + 3.0, tg, ob)
    with pytest.raises(PlannerConfigError, match="trajectory"):
        trajectory_fidelity([sol, other], wp, tg[:-1], ob)


def test_bad_inputs(exact2):
    with pytest.raises(PlannerConfigError, match="poses"):
        belief_trace(exact2, [10_000])
    with pytest.raises(PlannerConfigError, match="sigma0"):
        belief_trace(exact2, [0], sigma0=np.eye(5))
    empty = summarize([])
    assert empty.steps == 0 and np.isnan(empty.lambda_max)
