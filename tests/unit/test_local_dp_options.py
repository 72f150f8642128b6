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
