"""planner_core.rvi: ε-δ RVI exactness vs exhaustive search, greedy limit, threshold switching."""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner_core import rvi, rvi_mission
from planner_core.errors import PlannerConfigError, SolverError
from planner_core.kalman import covariance_update
from planner_core.pose_spaces import hemispherical_shells
from planner_core.stereo import P_R1, StereoCamera

INF = float("inf")


def _spd(rng, n, lo=0.05, hi=2.0):
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return q @ np.diag(rng.uniform(lo, hi, n)) @ q.T


# --------------------------------------------------------------------------- tiny problems
def _tiny_problem(seed, n_poses=4, n=2, travel=0.05, cost="trace", m=1, invisible=()):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 3.0, size=(n_poses, 2))
    q = np.array([[_spd(rng, n, 0.02, 3.0) for _ in range(n_poses)] for _ in range(m)])
    vis = np.ones((m, n_poses), dtype=bool)
    for i, w in invisible:
        vis[i, w] = False
        q[i, w] = np.nan
    prior = np.array([_spd(rng, n, 0.5, 2.0) for _ in range(m)])
    lm = rng.uniform(0.0, 3.0, size=(m, 2))
    return rvi.RviProblem(pos, q, vis, prior, lm, threshold=1e-3, travel_weight=travel, cost=cost)


def _seq_cost(problem, start, seq, sigma):
    """Cost of a pose sequence, with the Joseph-form KF update (independent of rvi's)."""
    total, here, covs = 0.0, start, [sigma]
    for w in seq:
        if problem.visible[0, w]:
            sigma = covariance_update(sigma, problem.q[0, w])
        total += float(rvi.cost_of(sigma, problem.cost)) + problem.travel_weight * float(
            np.linalg.norm(problem.positions[w] - problem.positions[here]))
        here = w
        covs.append(sigma)
    return total, np.array(covs)


def _brute_force(problem, start, horizon):
    best = (np.inf, None)
    for seq in itertools.product(range(problem.n_poses), repeat=horizon):
        c, _ = _seq_cost(problem, start, seq, problem.prior_covs[0])
        if c < best[0] - 1e-15:
            best = (c, seq)
    return best


@pytest.mark.parametrize("cost", ["trace", "logdet"])
@pytest.mark.parametrize("seed, n_poses, n", [(0, 3, 2), (1, 4, 2), (2, 4, 3), (3, 3, 3)])
def test_exact_rvi_equals_exhaustive_search(seed, n_poses, n, cost):
    p = _tiny_problem(seed, n_poses, n, cost=cost, invisible=[(0, 1)])
    best, seq = _brute_force(p, 0, 3)
    res = rvi.rvi_search(p, 0, 0, 3, epsilon=0.0, delta=0.0)
    assert res.cost == pytest.approx(best, rel=1e-10, abs=1e-12)
    own, covs = _seq_cost(p, 0, res.poses[1:], p.prior_covs[0])
    assert own == pytest.approx(res.cost, rel=1e-10, abs=1e-12)       # the plan is what it says
    np.testing.assert_allclose(res.covs, covs, rtol=1e-9, atol=1e-12)   # info form == Joseph
    assert res.poses[0] == 0 and len(res.poses) == 4
    assert res.n_expanded == n_poses + sum(res.retained[:-1]) * n_poses
    assert res.n_nodes == 1 + sum(res.retained)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), n_poses=st.integers(2, 4), n=st.sampled_from([2, 3]),
       travel=st.sampled_from([0.0, 0.02, 0.3]), start=st.integers(0, 3))
def test_exact_pruning_never_loses_the_optimum(seed, n_poses, n, travel, start):
    p = _tiny_problem(seed, n_poses, n, travel=travel)
    start = start % n_poses
    best, _ = _brute_force(p, start, 3)
    res = rvi.rvi_search(p, 0, start, 3, epsilon=0.0, delta=0.0)
    assert res.cost == pytest.approx(best, rel=1e-10, abs=1e-12)


def test_exact_pruning_actually_prunes():
    """With one pose repeated (a duplicate position) and zero travel, dominated nodes go."""
    total_kept, total_full = 0, 0
    for seed in range(8):
        p = _tiny_problem(seed, 4, 2, travel=0.0)
        res = rvi.rvi_search(p, 0, 0, 3, epsilon=0.0, delta=0.0)
        total_kept += res.n_nodes
        total_full += 1 + 4 + 16 + 64
    assert total_kept < total_full
    # δ = ∞ with ε = 0 (compare across poses) is still exact when travel is free
    for seed in range(6):
        p = _tiny_problem(seed, 4, 2, travel=0.0)
        best, _ = _brute_force(p, 0, 3)
        res = rvi.rvi_search(p, 0, 0, 3, epsilon=0.0, delta=INF)
        assert res.cost == pytest.approx(best, rel=1e-10)
        assert res.n_nodes <= 1 + 4 + 16 + 64


def _greedy(problem, landmark, start, horizon):
    here, sigma, poses = start, problem.prior_covs[landmark], [start]
    for _ in range(horizon):
        best, best_w, best_sig = np.inf, None, None
        for w in range(problem.n_poses):
            sig = covariance_update(sigma, problem.q[landmark, w]) if problem.visible[landmark, w] \
                else sigma
            c = float(rvi.cost_of(sig, problem.cost)) + problem.travel_weight * float(
                np.linalg.norm(problem.positions[w] - problem.positions[here]))
            if c < best - 1e-12:
                best, best_w, best_sig = c, w, sig
        here, sigma = best_w, best_sig
        poses.append(here)
    return poses


@pytest.mark.parametrize("seed", range(6))
def test_infinite_epsilon_delta_is_greedy(seed):
    p = _tiny_problem(seed, 6, 3, travel=0.1, invisible=[(0, 2)])
    res = rvi.rvi_search(p, 0, 1, 5, epsilon=INF, delta=INF)
    assert res.poses.tolist() == _greedy(p, 0, 1, 5)
    assert res.retained == (1,) * 5 and res.n_nodes == 6


def test_larger_epsilon_keeps_fewer_nodes_and_costs_no_less():
    p = _tiny_problem(5, 5, 2, travel=0.02)
    exact = rvi.rvi_search(p, 0, 0, 4, 0.0, 0.0)
    coarse = rvi.rvi_search(p, 0, 0, 4, 0.05, INF)
    assert coarse.n_nodes < exact.n_nodes
    assert coarse.cost >= exact.cost - 1e-12


def test_child_cap_raises_solver_error():
    p = _tiny_problem(0, 4, 2)
    with pytest.raises(SolverError, match="max_children"):
        rvi.rvi_search(p, 0, 0, 4, 0.0, 0.0, max_children=10)


def test_memory_is_measured():
    p = _tiny_problem(0, 4, 2)
    res = rvi.rvi_search(p, 0, 0, 3, 0.0, 0.0, measure_memory=True)
    assert res.peak_bytes > 0 and res.seconds > 0
    assert rvi.rvi_search(p, 0, 0, 3, measure_memory=False).peak_bytes == 0


@pytest.mark.parametrize("kwargs, field", [
    (dict(landmark=1), "landmark"), (dict(start_pose=9), "start_pose"),
    (dict(horizon=0), "horizon"), (dict(horizon=2.5), "horizon"),
    (dict(epsilon=-1.0), "epsilon"), (dict(delta=float("nan")), "delta"),
    (dict(start_cov=np.full((2, 2), np.nan)), "start_cov"),
    (dict(start_cov=-np.eye(2)), "start_cov"),
])
def test_search_rejects_bad_arguments(kwargs, field):
    p = _tiny_problem(0, 4, 2)
    args = dict(landmark=0, start_pose=0, horizon=2) | kwargs
    with pytest.raises(PlannerConfigError) as exc:
        rvi.rvi_search(p, **args)
    assert exc.value.field == field


def test_problem_validation():
    p = _tiny_problem(0, 3, 2)
    good = dict(positions=p.positions, q=p.q, visible=p.visible, prior_covs=p.prior_covs,
                landmarks=p.landmarks, threshold=1e-3)
    bad_q = np.array(p.q)
    bad_q[0, 0] = np.nan
    cases = [("positions", dict(positions=np.full((3, 2), np.nan))), ("q", dict(q=bad_q)),
             ("q", dict(q=-p.q)), ("visible", dict(visible=np.ones((1, 2), bool))),
             ("prior_covs", dict(prior_covs=np.zeros((1, 2, 2)))),
             ("landmarks", dict(landmarks=np.zeros((2, 2)))), ("threshold", dict(threshold=0.0)),
             ("threshold", dict(threshold=float("nan"))), ("travel_weight", dict(travel_weight=-1)),
             ("cost", dict(cost="max"))]
    for field, change in cases:
        with pytest.raises(PlannerConfigError) as exc:
            rvi.RviProblem(**(good | change))
        assert exc.value.field == field
    with pytest.raises(PlannerConfigError):
        rvi.cost_of(np.eye(2), "max")


# --------------------------------------------------------------------------- missions
def _line_problem(threshold=0.05, travel=0.01):
    """Two landmarks 10 apart on the x axis, three candidate poses next to each."""
    lm = np.array([[0.0, 0.0], [10.0, 0.0]])
    pos = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [10.0, 1.0], [11.0, 0.0], [10.0, -1.0],
                    [4.0, 0.0]])
    m, n_w = 2, len(pos)
    q = np.full((m, n_w, 2, 2), np.nan)
    vis = np.zeros((m, n_w), dtype=bool)
    for i in range(m):
        for w in range(n_w):
            d = pos[w] - lm[i]
            r = np.linalg.norm(d)
            if r <= 1.5:
                u = d / r
                q[i, w] = 0.5 * np.outer(u, u) + 0.01 * (np.eye(2) - np.outer(u, u))
                vis[i, w] = True
    prior = np.repeat(np.eye(2)[None], m, axis=0)
    return rvi.RviProblem(pos, q, vis, prior, lm, threshold, travel)


def test_mission_switches_to_nearest_unfinished_landmark_at_threshold():
    p = _line_problem()
    mission = rvi_mission.rvi_plan(p, 6, horizon=3, epsilon=0.0, delta=0.0)
    assert mission.finished.all()
    assert np.all(np.linalg.eigvalsh(mission.covs)[:, -1] < p.threshold)
    # the start (x = 4) is nearer landmark 0: it is sensed first, then landmark 1
    order = [t for t, _ in itertools.groupby(mission.targets.tolist()) if t >= 0]
    assert order == [0, 1]
    assert mission.poses[0] == 6 and mission.targets[0] == -1 and not mission.observe[0]
    # every plan ends exactly when its landmark crosses the threshold, not later
    covs = {0: np.eye(2), 1: np.eye(2)}
    for w, t in zip(mission.poses[1:], mission.targets[1:]):
        assert np.linalg.eigvalsh(covs[t])[-1] >= p.threshold      # still unfinished here
        if p.visible[t, w]:
            covs[t] = covariance_update(covs[t], p.q[t, w])
    for t in (0, 1):
        np.testing.assert_allclose(covs[t], mission.covs[t], rtol=1e-9, atol=1e-12)
    assert [r.finished for r in mission.plans].count(True) == 2
    assert mission.planning_seconds > 0 and mission.peak_bytes > 0
    assert mission.length == pytest.approx(
        float(np.sum(np.linalg.norm(np.diff(mission.waypoints, axis=0), axis=1))))


def test_mission_receding_horizon_and_execute_steps():
    p = _line_problem(threshold=0.01)
    full = rvi_mission.rvi_plan(p, 6, horizon=2)
    one = rvi_mission.rvi_plan(p, 6, horizon=2, execute_steps=1)
    assert full.finished.all() and one.finished.all()
    assert all(r.steps <= 2 for r in full.plans) and all(r.steps == 1 for r in one.plans)
    assert len(one.plans) == len(one.poses) - 1


def test_mission_gives_up_an_invisible_landmark():
    p = _line_problem()
    vis = np.array(p.visible)
    vis[1] = False
    q = np.array(p.q)
    q[1] = np.nan
    p2 = rvi.RviProblem(p.positions, q, vis, p.prior_covs, p.landmarks, p.threshold)
    mission = rvi_mission.rvi_plan(p2, 6, horizon=2)
    assert mission.finished.tolist() == [True, False]


def test_mission_rejects_bad_arguments():
    p = _line_problem()
    with pytest.raises(PlannerConfigError):
        rvi_mission.rvi_plan(p, 99, horizon=2)
    with pytest.raises(PlannerConfigError):
        rvi_mission.rvi_plan(p, 0, horizon=2, execute_steps=0)


def test_build_problem_from_shells_and_range_band():
    cam = StereoCamera.from_fov(1024, 1024, 70.0)
    means = np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]])
    spaces = [hemispherical_shells(mu, 40, (20.0, 40.0)) for mu in means]
    prior = np.repeat(np.eye(3)[None], 2, axis=0)
    free = rvi.build_rvi_problem(spaces, means, prior, cam, P_R1, 1e-3)
    band = rvi.build_rvi_problem(spaces, means, prior, cam, P_R1, 1e-3, range_band=(20.0, 40.0))
    assert free.positions.shape == (80, 3) and free.q.shape == (2, 80, 3, 3)
    rng0 = np.linalg.norm(free.positions - means[0], axis=1)
    assert band.visible[0].tolist() == ((rng0 >= 20 - 1e-6) & (rng0 <= 40 + 1e-6)
                                        & free.visible[0]).tolist()
    assert band.visible[0, :40].all()                       # its own shells are all in band
    assert np.isnan(band.q[0][~band.visible[0]]).all()
    with pytest.raises(PlannerConfigError):
        rvi.build_rvi_problem(spaces, means, prior, cam, P_R1, 1e-3, range_band=(5.0, 1.0))
    with pytest.raises(PlannerConfigError):
        rvi.build_rvi_problem(spaces[:1], means, prior, cam, P_R1, 1e-3)


# --------------------------------------------------------------------------- issue 15 options
@pytest.mark.parametrize("seed, n", [(4, 2), (5, 3)])
def test_rms_cost_rvi_equals_exhaustive_search(seed, n):
    p = _tiny_problem(seed, n_poses=3, n=n, cost="rms")
    for horizon in (1, 2, 3):
        res = rvi.rvi_search(p, 0, 0, horizon)
        want, _ = _brute_force(p, 0, horizon)
        assert res.cost == pytest.approx(want, rel=1e-12)
    np.testing.assert_allclose(rvi.cost_of(np.eye(2) * 4.0, "rms"), np.sqrt(8.0))


def test_candidate_subset_restricts_every_step():
    p = _tiny_problem(6, n_poses=5, travel=0.01)
    sub = [1, 3]
    res = rvi.rvi_search(p, 0, 0, 3, candidates=sub)
    assert set(res.poses[1:].tolist()) <= set(sub) and res.poses[0] == 0
    best = np.inf
    for seq in itertools.product(sub, repeat=3):
        best = min(best, _seq_cost(p, 0, seq, p.prior_covs[0])[0])
    assert res.cost == pytest.approx(best, rel=1e-12)
    with pytest.raises(PlannerConfigError, match="candidates"):
        rvi.rvi_search(p, 0, 0, 2, candidates=[7])


def test_memory_budget_stops_a_search_before_the_step_that_would_pass_it():
    p = _tiny_problem(7, n_poses=4)
    need = rvi.step_bytes(4, 4, 2)                 # step 2: 4 retained x 4 poses
    assert need == 4 * 4 * 8 * (3 * 4 + 8)
    with pytest.raises(SolverError, match="memory budget"):
        rvi.rvi_search(p, 0, 0, 3, memory_budget=need - 1)
    rvi.rvi_search(p, 0, 0, 1, memory_budget=need - 1)      # one step fits
    with pytest.raises(PlannerConfigError, match="memory_budget"):
        rvi.rvi_search(p, 0, 0, 1, memory_budget=-1.0)


def test_mission_selected_candidates_and_budgets():
    p = _line_problem()
    owners = np.where(p.positions[:, 0] < 4.0, 0, 1)
    p2 = rvi.RviProblem(p.positions, p.q, p.visible, p.prior_covs, p.landmarks, p.threshold,
                        p.travel_weight, owners=owners)
    mission = rvi_mission.rvi_plan(p2, 6, horizon=2, candidates="selected")
    assert mission.finished.all()
    for w, t in zip(mission.poses[1:], mission.targets[1:]):
        assert owners[w] == t                       # every step stays on the selected space
    with pytest.raises(SolverError, match="time budget"):
        rvi_mission.rvi_plan(p2, 6, horizon=2, time_budget=1e-9)
    with pytest.raises(PlannerConfigError, match="candidates"):
        rvi_mission.rvi_plan(p2, 6, horizon=2, candidates="nearby")
    with pytest.raises(PlannerConfigError, match="owners"):
        rvi.RviProblem(p.positions, p.q, p.visible, p.prior_covs, p.landmarks, p.threshold,
                       owners=np.full(len(p.positions), 5))
    # built problems know which landmark owns each pose
    cam = StereoCamera.from_fov(1024, 1024, 70.0)
    means = np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]])
    spaces = [hemispherical_shells(mu, 10, (20.0, 40.0)) for mu in means]
    built = rvi.build_rvi_problem(spaces, means, np.repeat(np.eye(3)[None], 2, axis=0), cam,
                                  P_R1, 1e-3)
    assert built.owners.tolist() == [0] * 10 + [1] * 10
