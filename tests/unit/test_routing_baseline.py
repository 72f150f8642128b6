"""Routing baselines: brute force by hand, OR-Tools vs the exact optimum, bad input."""
import itertools
import math

import numpy as np
import pytest

from planner_core.errors import PlannerConfigError
from planner_core.routing_baseline import RoutingInstance, brute_force, solve_ortools
from planner_core.task_fixtures import synthetic_tasks
from planner_core.tasks import ClusterTask, TaskTrajectory
from planner_core.team_sim import bottom_edge_starts


def _t(j, pts):
    return TaskTrajectory.build(j, np.array(pts, float))


@pytest.fixture
def three():
    """c0: entries (10,0)->(12,0) [L 2] and (12,0)->(10,0) [L 2]; c1: (20,0)->(20,5) [L 5];
    c2: (0,10)->(0,12) [L 2]. Depot (0,0)."""
    return [ClusterTask.build(0, [_t(0, [[10, 0], [12, 0]]), _t(1, [[12, 0], [10, 0]])]),
            ClusterTask.build(1, [_t(0, [[20, 0], [20, 5]])]),
            ClusterTask.build(2, [_t(0, [[0, 10], [0, 12]])])]


def _enumerate_one_robot(tasks, depot):
    """Every order and entry choice, costed from scratch (independent of the module)."""
    best = (math.inf, None)
    for order in itertools.permutations(tasks):
        for entries in itertools.product(*[range(t.n_entries) for t in order]):
            x, cost = np.asarray(depot, float), 0.0
            for t, j in zip(order, entries):
                tr = t.trajectories[j]
                cost += math.dist(x, tr.waypoints[0]) + tr.length
                x = tr.waypoints[-1]
            cost += math.dist(x, depot)
            if cost < best[0]:
                best = (cost, tuple((t.cluster_id, j) for t, j in zip(order, entries)))
    return best


def test_brute_force_by_hand_three_clusters(three):
    inst = RoutingInstance.from_tasks(three, [[0.0, 0.0]])
    sol = brute_force(inst, "min_sum")
    # best tour: depot -> c0 via (10,0) -> c1 -> c2 -> depot
    #   10 + 2 + |(12,0)-(20,0)| + 5 + |(20,5)-(0,10)| + 2 + 12 = 39 + sqrt(425)
    expected = 10 + 2 + 8 + 5 + math.sqrt(425.0) + 2 + 12
    assert sol.total == pytest.approx(expected, rel=1e-12)
    assert sol.routes == (((0, 0), (1, 0), (2, 0)),)
    assert _enumerate_one_robot(three, (0.0, 0.0))[0] == pytest.approx(expected, rel=1e-12)
    assert sol.optimal and sol.makespan == sol.total
    # the reverse direction with entry 1 of c0 is worse: 12 + sqrt(125) + ... checked above
    assert inst.route_cost(0, [(2, 0), (1, 0), (0, 1)]) == pytest.approx(
        10 + 2 + math.sqrt(20 ** 2 + 12 ** 2) + 5 + math.sqrt(8 ** 2 + 5 ** 2) + 2 + 10)


def test_open_routes_by_hand(three):
    inst = RoutingInstance.from_tasks(three, [[0.0, 0.0]], closed=False)
    sol = brute_force(inst, "min_sum")
    # best open path: c2 (10 + 2), then c0 from (0,12) via (10,0) (sqrt(244)) + 2,
    # then c1 from (12,0): 8 + 5 -> 27 + sqrt(244)
    assert sol.total == pytest.approx(10 + 2 + math.sqrt(244.0) + 2 + 8 + 5, rel=1e-12)
    assert sol.routes == (((2, 0), (0, 0), (1, 0)),)
    ort = solve_ortools(inst, "min_sum", time_limit=0.5)
    assert ort.total == pytest.approx(sol.total, rel=1e-9)
    assert inst.route_cost(0, []) == 0.0


def test_brute_force_two_robots_min_sum_and_min_max(three):
    inst = RoutingInstance.from_tasks(three, [[0.0, 0.0], [20.0, -1.0]])
    ms = brute_force(inst, "min_sum")
    # exhaustive check over assignments (each cluster to robot 0 or 1)
    best_sum, best_max = math.inf, math.inf
    for assign in itertools.product([0, 1], repeat=3):
        costs = []
        for r, depot in enumerate(inst.depots):
            sub = [t for t, a in zip(three, assign) if a == r]
            costs.append(_enumerate_one_robot(sub, depot)[0] if sub else 0.0)
        best_sum, best_max = min(best_sum, sum(costs)), min(best_max, max(costs))
    assert ms.total == pytest.approx(best_sum, rel=1e-12)
    mm = brute_force(inst, "min_max")
    assert mm.makespan == pytest.approx(best_max, rel=1e-12)
    assert mm.value == mm.makespan and ms.value == ms.total
    assert sorted(c for rt in ms.routes for c, _ in rt) == [0, 1, 2]


@pytest.mark.parametrize("seed, robots", [(0, 1), (1, 2), (2, 3)])
def test_ortools_matches_brute_force_on_tiny_instances(seed, robots):
    tasks = synthetic_tasks(18, 500.0, 300.0, seed=seed, max_size=4, ring_points=5,
                            arc_points=2, ring_radius=10.0)
    assert len(tasks) <= 8
    inst = RoutingInstance.from_tasks(tasks, bottom_edge_starts(tasks, robots))
    for obj in ("min_sum", "min_max"):
        exact = brute_force(inst, obj)
        ort = solve_ortools(inst, obj, time_limit=1.0)
        assert ort.value >= exact.value - 1e-6
        assert ort.value == pytest.approx(exact.value, rel=1e-6, abs=1e-2)
        assert sorted(c for rt in ort.routes for c, _ in rt) == sorted(t.cluster_id for t in tasks)
        for r, rt in enumerate(ort.routes):
            assert ort.route_costs[r] == pytest.approx(inst.route_cost(r, rt))


def test_ortools_use_all_robots(three):
    inst = RoutingInstance.from_tasks(three, [[0.0, 0.0], [0.0, 0.5]])
    free = solve_ortools(inst, "min_sum", time_limit=0.5)
    forced = solve_ortools(inst, "min_sum", time_limit=0.5, use_all_robots=True)
    assert all(forced.routes) and forced.total >= free.total - 1e-9
    with pytest.raises(PlannerConfigError):
        solve_ortools(RoutingInstance.from_tasks(three, np.zeros((4, 2))), use_all_robots=True)


def test_bad_input(three):
    with pytest.raises(PlannerConfigError):
        RoutingInstance.from_tasks(three, [[0.0, 0.0, 0.0]])
    with pytest.raises(PlannerConfigError):
        RoutingInstance.from_tasks(three, [[np.nan, 0.0]])
    inst = RoutingInstance.from_tasks(three, [[0.0, 0.0]])
    with pytest.raises(PlannerConfigError):
        brute_force(inst, "fastest")
    with pytest.raises(PlannerConfigError):
        solve_ortools(inst, "min_sum", time_limit=0.0)
    big = synthetic_tasks(100, 1000.0, 1000.0, seed=0, max_size=5)
    with pytest.raises(PlannerConfigError):
        brute_force(RoutingInstance.from_tasks(big, [[0.0, 0.0]]))


def test_pruning_is_exact_and_warm_start_never_worse():
    tasks = synthetic_tasks(18, 500.0, 300.0, seed=4, max_size=4, ring_points=5, arc_points=2,
                            ring_radius=10.0)
    inst = RoutingInstance.from_tasks(tasks, bottom_edge_starts(tasks, 2))
    red, dom = inst.pruned()
    assert red.entry_points.shape[0] <= inst.entry_points.shape[0]
    assert np.array_equal(np.unique(red.entry_cluster), np.arange(inst.n_clusters))
    for obj in ("min_sum", "min_max"):
        assert brute_force(red, obj).value == pytest.approx(brute_force(inst, obj).value, rel=1e-12)
    # every entry maps to an entry at least as good whatever comes before / after
    for e in range(inst.entry_points.shape[0]):
        a = dom[e]
        slack = (np.linalg.norm(red.entry_points[a] - inst.entry_points[e]) + red.lengths[a]
                 + np.linalg.norm(red.end_points[a] - inst.end_points[e]))
        assert red.entry_cluster[a] == inst.entry_cluster[e] and slack <= inst.lengths[e] + 1e-12
    # a poor initial solution (all clusters on robot 0, entry row 0) is only improved
    poor = [[(t.cluster_id, 0) for t in tasks], []]
    sol = solve_ortools(inst, "min_max", time_limit=0.6, initial_routes=poor,
                        strategies=("PATH_CHEAPEST_ARC",))
    assert sol.makespan <= inst.route_cost(0, poor[0]) + 1e-9
    with pytest.raises(PlannerConfigError):
        solve_ortools(inst, time_limit=0.2, initial_routes=[poor[0][1:], []])
    with pytest.raises(PlannerConfigError):
        solve_ortools(inst, time_limit=0.2, initial_routes=[poor[0]])


@pytest.mark.parametrize("objective", ["min_sum", "min_max"])
def test_warm_start_survives_a_time_limit_too_short_to_read_it(objective):
    """1 ms per start is too short for OR-Tools to read the routes back (status 4, timeout),
    as a loaded CI machine made the vi-c team command's 0.2 s per start: the given routes
    still come back, never a worse route and never SolverError."""
    tasks = synthetic_tasks(40, 2000.0, 1000.0, seed=4, max_size=4, ring_points=8, arc_points=3,
                            ring_radius=10.0)
    inst = RoutingInstance.from_tasks(tasks, bottom_edge_starts(tasks, 8))
    ids = [t.cluster_id for t in tasks]
    given = [[(c, 0) for c in ids[r::8]] for r in range(8)]
    costs = [inst.route_cost(r, rt) for r, rt in enumerate(given)]
    sol = solve_ortools(inst, objective, time_limit=0.001, initial_routes=given)
    assert sol.value <= (sum(costs) if objective == "min_sum" else max(costs)) + 1e-9
    assert sorted(c for rt in sol.routes for c, _ in rt) == sorted(ids)
    assert np.allclose(sol.route_costs, [inst.route_cost(r, rt) for r, rt in enumerate(sol.routes)])
