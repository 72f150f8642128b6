"""planner_core.local_dp options: running objective, no gaining stays, eq. 2 timing."""
from dataclasses import replace

import numpy as np
import pytest

from planner_core.covariance_space import CovarianceSpace, CovarianceSpaceConfig
from planner_core.errors import PlannerConfigError
from planner_core.local_dp import LocalProblem, TransitionTables, bellman_residual, solve_local, \
    solve_local_plain, step_reward_table
from planner_core.pose_spaces import hemispherical_shells
from planner_core.stereo import StereoCamera


@pytest.fixture(scope="module")
def small():
    ps = hemispherical_shells(np.zeros(3), 24, np.array([20.0, 30.0, 40.0]), 0)
    cs = CovarianceSpace(CovarianceSpaceConfig(6, 3, 20, 9.0, 3.0, 1.0, n=3, rounding="log",
                                               direction_rule="uniform"))
    prob = LocalProblem(ps, cs, StereoCamera.from_fov(), prior_cov=np.eye(3), rho=0.01,
                        gamma=0.95)
    return prob, TransitionTables.build(prob)


def _plain_bellman(prob, tables, observe_first=False, allow_stay=True, tol=1e-11):
    """Textbook value iteration with explicit loops over actions (independent of the solver)."""
    n_w, n_c = prob.pose_space.size, prob.cov_space.size
    rho, gamma = prob.rho, prob.gamma
    w_reward = step_reward_table(tables.info_reward, tables.post_trace, rho, prob.objective)
    if prob.residual_weight:       # written out here, not taken from the solver's table
        completes = (tables.next_cov == 0) & (np.arange(n_c)[:, None] > 0)
        w_reward = np.where(completes, (1.0 + prob.residual_weight) * w_reward, w_reward)
    d = tables.distances
    nxt = tables.next_cov
    v = np.zeros((n_w, n_c))
    for _ in range(20000):
        new = np.full_like(v, -np.inf)
        for w in range(n_w):
            for w2 in range(n_w):
                if observe_first:      # eq. 2: observe at w, then move to w2
                    val = w_reward[:, w] - rho * d[w, w2] + gamma * v[w2, nxt[:, w]]
                    val[0] = -rho * d[w, w2] + gamma * v[w2, 0]
                else:
                    if not allow_stay and w2 == w:
                        ok = nxt[:, w] == np.arange(n_c)
                        val = np.where(ok, w_reward[:, w] + gamma * v[w, nxt[:, w]], -np.inf)
                    else:
                        val = w_reward[:, w2] - rho * d[w, w2] + gamma * v[w2, nxt[:, w2]]
                new[w] = np.maximum(new[w], val)
        if np.max(np.abs(new - v)) < tol:
            return new
        v = new
    raise AssertionError("plain VI did not converge")


def test_running_objective_matches_textbook_value_iteration(small):
    prob, tables = small
    run = replace(prob, objective="running")
    sol = solve_local(run, tables=tables, tol=1e-10)
    want = _plain_bellman(run, tables)
    np.testing.assert_allclose(sol.value, want, atol=1e-8)
    assert bellman_residual(sol) < 1e-9
    assert np.all(sol.value <= 1e-12) and np.all(sol.value[:, 0] == 0.0)
    # the step that completes the estimate still pays for the unprojected posterior
    w_reward = step_reward_table(tables.info_reward, tables.post_trace, run.rho, "running")
    into_zero = (tables.next_cov == 0) & (np.arange(prob.cov_space.size)[:, None] > 0)
    assert into_zero.any() and np.all(w_reward[into_zero] < 0)
    plain = solve_local_plain(run, tables=tables, tol=1e-10)
    np.testing.assert_allclose(plain.value, sol.value, atol=1e-7)


def test_running_objective_rollouts_pay_until_the_zero_state(small):
    prob, tables = small
    run = solve_local(replace(prob, objective="running"), tables=tables)
    for w0 in prob.pose_space.boundary[:6]:
        ro = run.rollout(int(w0))
        assert ro.k > 0 and ro.covs[-1] == 0           # every estimate is completed
        assert np.all(ro.rewards < 0)                   # and every step before costs
        assert ro.discounted_reward(prob.gamma) == pytest.approx(run.value[w0, run.prior_index],
                                                                abs=1e-9)


def test_no_gaining_stay_matches_textbook_value_iteration(small):
    prob, tables = small
    ns = replace(prob, allow_stay=False)
    sol = solve_local(ns, tables=tables, tol=1e-10)
    np.testing.assert_allclose(sol.value, _plain_bellman(ns, tables, allow_stay=False), atol=1e-8)
    assert bellman_residual(sol) < 1e-9
    np.testing.assert_allclose(solve_local_plain(ns, tables=tables, tol=1e-10).value, sol.value,
                               atol=1e-7)
    # the policy never stays where a view would change the state
    stay = sol.policy == np.arange(prob.pose_space.size)[:, None]
    gains = (tables.next_cov != np.arange(prob.cov_space.size)[:, None]).T
    assert not np.any(stay & gains)
    # removing actions never helps
    full = solve_local(prob, tables=tables)
    assert np.all(sol.value <= full.value + 1e-9)


def test_eq2_timing_is_the_shifted_destination_form(small):
    prob, tables = small
    og = replace(prob, observe="origin")
    assert og.travel_weight == pytest.approx(prob.rho / prob.gamma)
    sol = solve_local(og, tables=tables, tol=1e-10)
    x = _plain_bellman(prob, tables, observe_first=True)     # eq. 2 value, by definition
    # X(w, c) = (1 - rho) g(c, w) + gamma V'(w, next(c, w))
    g = (1 - prob.rho) * tables.info_reward
    n_c = prob.cov_space.size
    for w in range(0, prob.pose_space.size, 5):
        nxt = tables.next_cov[:, w]
        shifted = g[:, w] + prob.gamma * sol.value[w, nxt]
        shifted[0] = prob.gamma * sol.value[w, 0]
        np.testing.assert_allclose(x[w, 1:n_c], shifted[1:], atol=1e-7)
    # its rollout observes at the start pose first, and its discounted reward is X
    w0 = int(np.argmax(prob.pose_space.radii))
    ro = sol.rollout(w0)
    assert ro.poses[0] == ro.poses[1] == w0
    assert ro.discounted_reward(prob.gamma) == pytest.approx(x[w0, sol.prior_index], abs=1e-7)


def test_option_values_are_validated(small):
    prob, _ = small
    with pytest.raises(PlannerConfigError, match="objective"):
        replace(prob, objective="greedy")
    with pytest.raises(PlannerConfigError, match="observe"):
        replace(prob, observe="before")
    with pytest.raises(PlannerConfigError, match="allow_stay"):
        replace(prob, allow_stay="no")
    with pytest.raises(PlannerConfigError, match="post_trace"):
        step_reward_table(np.zeros((2, 2)), None, 0.1, "running")


def test_residual_weight_matches_textbook_value_iteration(small):
    prob, tables = small
    run = replace(prob, objective="running", residual_weight=2.5)
    sol = solve_local(run, tables=tables, tol=1e-10)
    np.testing.assert_allclose(sol.value, _plain_bellman(run, tables), atol=1e-8)
    plain = solve_local_plain(run, tables=tables, tol=1e-10)
    np.testing.assert_allclose(plain.value, sol.value, atol=1e-7)
    assert sol.residual_weight == 2.5
    # the solution's own step rewards carry the weight: rollouts sum to the value
    for w0 in prob.pose_space.boundary[:4]:
        ro = sol.rollout(int(w0))
        assert ro.discounted_reward(prob.gamma) == pytest.approx(sol.value[w0, sol.prior_index],
                                                                abs=1e-9)


def test_residual_weight_scales_only_the_completing_steps(small):
    prob, tables = small
    base = step_reward_table(tables.info_reward, tables.post_trace, prob.rho, "running")
    got = step_reward_table(tables.info_reward, tables.post_trace, prob.rho, "running",
                            tables.next_cov, 3.0)
    completes = (tables.next_cov == 0) & (np.arange(prob.cov_space.size)[:, None] > 0)
    assert completes.any() and (~completes[1:]).any()
    np.testing.assert_array_equal(got[completes], 4.0 * base[completes])
    np.testing.assert_array_equal(got[~completes], base[~completes])
    assert np.all(got[0] == 0.0)
    with pytest.raises(PlannerConfigError, match="next_cov"):
        step_reward_table(tables.info_reward, tables.post_trace, prob.rho, "running", None, 1.0)


def _final_residual(sol, w0):
    """Discounted cost of the completing step of the rollout from ``(w0, prior)`` at κ = 0
    (0 if the rollout ends in a non-zero fixed point instead of completing)."""
    ro = sol.rollout(int(w0))
    k = int(ro.k)
    assert k > 0
    if ro.covs[k] != 0:
        return 0.0
    c_before, w_last = int(ro.covs[k - 1]), int(ro.poses[k])
    return sol.gamma ** (k - 1) * (1.0 - sol.rho) * np.sqrt(sol.post_trace[c_before, w_last])


def test_a_larger_residual_weight_never_leaves_more_residual(small):
    """Parametric optimality: with J(π) = J_0(π) - κ T(π) maximized exactly, κ1 < κ2 implies
    T(π_κ2) <= T(π_κ1) for the discounted residual T of the completing step, from any start."""
    prob, tables = small
    sols = [solve_local(replace(prob, objective="running", residual_weight=k), tables=tables,
                        tol=1e-11) for k in (0.0, 1.0, 4.0, 10.0)]
    for w0 in prob.pose_space.boundary:
        res = [_final_residual(s, w0) for s in sols]
        assert all(b <= a + 1e-9 for a, b in zip(res, res[1:])), (int(w0), res)
        assert all(r > 0 for r in res[:3])             # moderate weights still complete
    first = np.array([_final_residual(sols[0], w) for w in prob.pose_space.boundary])
    last = np.array([_final_residual(sols[-1], w) for w in prob.pose_space.boundary])
    assert np.any(last < first - 1e-6)            # the weight changes some final views


@pytest.mark.parametrize("bad", [-0.5, float("nan"), float("inf"), "x", True])
def test_residual_weight_is_validated(small, bad):
    prob, _ = small
    with pytest.raises(PlannerConfigError, match="residual_weight"):
        replace(prob, objective="running", residual_weight=bad)


def test_residual_weight_needs_the_running_objective(small):
    prob, _ = small
    with pytest.raises(PlannerConfigError, match="running objective only"):
        replace(prob, residual_weight=1.0)
    # gamma 0.95: at kappa >= 19 completing costs more than never completing
    with pytest.raises(PlannerConfigError, match="below gamma / .1 - gamma. = 19"):
        replace(prob, objective="running", residual_weight=19.0)
    assert replace(prob, objective="running", residual_weight=18.9).residual_weight == 18.9
    assert replace(prob, residual_weight=0.0).residual_weight == 0.0
