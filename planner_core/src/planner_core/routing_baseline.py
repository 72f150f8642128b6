"""Centralized baselines for the cluster allocation: OR-Tools routing and exact brute force.

Model (the same costs the auction pays)
---------------------------------------
Robot ``r`` starts and ends at its depot ``o_r`` (closed routes: the auction robots return
to their depot too, and the team simulator's distance includes that return; open routes,
``closed=False``, drop the last leg and compare with the simulator's ``open_distance``). Serving
cluster ``q`` from entry ``j`` means driving straight to the entry point ``p_{q,j}``,
following ``ξ_{q,j}`` (length ``L_{q,j}``) and ending at ``e_{q,j} = ξ_{q,j}(L_{q,j})``.
A route ``o_r -> (q_1, j_1) -> ... -> (q_m, j_m) -> o_r`` costs

    ‖o_r - p_{q_1 j_1}‖ + Σ_{i<m} [L_{q_i j_i} + ‖e_{q_i j_i} - p_{q_{i+1} j_{i+1}}‖]
        + L_{q_m j_m} + ‖e_{q_m j_m} - o_r‖

(:meth:`RoutingInstance.route_cost`). Every cluster is served exactly once, by one robot,
from an entry of the solver's choice: a *generalized* VRP (one node per entry point,
one mandatory disjunction per cluster). The auction chooses entries by eq. 14 (closest to
the robot) and pays the same terms, plus any detours after lost auctions, so every auction
run costs at least the GVRP optimum (also for the makespan: a robot moves at most ``δℓ``
per step, so ``makespan_steps · δℓ >=`` its route length).

Objectives: ``min_sum`` (total distance) and ``min_max`` (largest route = makespan at unit
speed). :func:`solve_ortools` is OR-Tools' RoutingModel (a first solution, then guided local
search until the time limit); integer arc costs are the float costs rounded to
``1/scale``, the reported costs are recomputed exactly from the routes. Several
first-solution strategies are tried (the time limit is split between them) because
single starts of the GVRP get stuck above the optimum. :func:`brute_force`
is exact (Held-Karp over subsets and entries per robot, then a subset DP over robots) for
small instances (``<= 10`` clusters, ``<= 4`` robots).
"""
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError, SolverError
from .tasks import validate_tasks

logger = logging.getLogger(__name__)

__all__ = ["RoutingInstance", "RoutingSolution", "solve_ortools", "brute_force",
           "MAX_BRUTE_CLUSTERS", "MAX_BRUTE_ROBOTS", "DEFAULT_STRATEGIES"]

MAX_BRUTE_CLUSTERS = 10
MAX_BRUTE_ROBOTS = 4
OBJECTIVES = ("min_sum", "min_max")


@dataclass(frozen=True, eq=False)
class RoutingInstance:
    """Cluster tasks flattened to entry nodes, plus the depots.

    Attributes
    ----------
    cluster_ids : ndarray of int, shape ``(P,)``
    depots : ndarray, shape ``(N, d)``
    entry_points, end_points : ndarray, shape ``(E, d)``
        ``p_{q,j}`` and ``e_{q,j}`` of every entry row of every cluster.
    lengths : ndarray, shape ``(E,)``
        ``L_{q,j}``.
    entry_cluster : ndarray of int, shape ``(E,)``
        Cluster *position* (0..P-1) of each entry row.
    entry_row : ndarray of int, shape ``(E,)``
        Row of the entry inside its task (index into ``task.trajectories``).
    closed : bool
        Routes return to the depot (default, as the auction robots do); ``False``: open
        routes ending at the last cluster's end point.
    """

    cluster_ids: np.ndarray
    depots: np.ndarray
    entry_points: np.ndarray
    end_points: np.ndarray
    lengths: np.ndarray
    entry_cluster: np.ndarray
    entry_row: np.ndarray
    closed: bool = True

    @classmethod
    def from_tasks(cls, tasks, depots, closed=True):
        """Instance for ``tasks`` and depots ``(N, d)`` (``closed``: routes return home).

        Raises
        ------
        PlannerConfigError
            ``"depots"`` if not a finite ``(N, d)`` array of the tasks' dimension.
        """
        tasks = validate_tasks(tasks)
        dep = np.array(depots, dtype=float)
        if dep.ndim != 2 or dep.shape[0] < 1 or dep.shape[1] != tasks[0].dim \
                or not np.all(np.isfinite(dep)):
            raise PlannerConfigError("depots", f"must be a finite (N, {tasks[0].dim}) array")
        return cls(
            cluster_ids=np.array([t.cluster_id for t in tasks]),
            depots=dep,
            entry_points=np.concatenate([t.entry_points for t in tasks]),
            end_points=np.concatenate([t.end_points for t in tasks]),
            lengths=np.concatenate([t.lengths for t in tasks]),
            entry_cluster=np.concatenate([np.full(t.n_entries, k) for k, t in enumerate(tasks)]),
            entry_row=np.concatenate([np.arange(t.n_entries) for t in tasks]),
            closed=bool(closed))

    @property
    def n_clusters(self):
        return self.cluster_ids.size

    @property
    def n_robots(self):
        return self.depots.shape[0]

    def entry_node(self, cluster_id, row):
        """Flat entry index of ``(cluster_id, row)``."""
        k = int(np.flatnonzero(self.cluster_ids == cluster_id)[0])
        return int(np.flatnonzero((self.entry_cluster == k) & (self.entry_row == row))[0])

    def route_cost(self, robot, route):
        """Exact cost of ``route`` = sequence of ``(cluster_id, entry_row)`` for ``robot``."""
        x = self.depots[robot]
        cost = 0.0
        for cid, row in route:
            e = self.entry_node(cid, row)
            cost += float(np.linalg.norm(self.entry_points[e] - x)) + float(self.lengths[e])
            x = self.end_points[e]
        if not self.closed or not route:
            return cost
        return cost + float(np.linalg.norm(self.depots[robot] - x))

    def pruned(self):
        """Drop dominated entries (exact): entry ``b`` of a cluster is dominated by entry ``a``
        of the same cluster if ``‖p_b - p_a‖ + L_a + ‖e_a - e_b‖ <= L_b`` — then serving the
        cluster via ``a`` is never worse, whatever comes before and after (triangle
        inequality); the relation is transitive, ties keep the lower index.

        Returns
        -------
        reduced : RoutingInstance
            Same clusters and depots, only the undominated entries.
        dominator : ndarray of int, shape ``(E,)``
            For every entry of ``self``, the index in ``reduced`` of an entry at least as good.
        """
        E = self.entry_points.shape[0]
        keep = np.ones(E, bool)
        for k in range(self.n_clusters):
            idx = np.flatnonzero(self.entry_cluster == k)
            p, e, L = self.entry_points[idx], self.end_points[idx], self.lengths[idx]
            dom = (np.linalg.norm(p[:, None] - p[None], axis=-1) + L[:, None]
                   + np.linalg.norm(e[:, None] - e[None], axis=-1)) <= L[None, :]
            np.fill_diagonal(dom, False)
            lower = np.arange(idx.size)[:, None] < np.arange(idx.size)[None, :]
            keep[idx] = ~(dom & (~dom.T | lower)).any(axis=0)
        kept = np.flatnonzero(keep)
        pos = np.full(E, -1, np.int64)
        pos[kept] = np.arange(kept.size)
        dominator = pos.copy()
        for b in np.flatnonzero(~keep):
            same = np.flatnonzero((self.entry_cluster == self.entry_cluster[b]) & keep)
            cost = (np.linalg.norm(self.entry_points[same] - self.entry_points[b], axis=1)
                    + self.lengths[same]
                    + np.linalg.norm(self.end_points[same] - self.end_points[b], axis=1))
            dominator[b] = pos[same[int(np.argmin(cost))]]
        reduced = RoutingInstance(self.cluster_ids, self.depots, self.entry_points[kept],
                                  self.end_points[kept], self.lengths[kept],
                                  self.entry_cluster[kept], self.entry_row[kept], self.closed)
        return reduced, dominator

    def transfer(self):
        """``T[a, b] = L_a + ‖e_a - p_b‖``: finish entry ``a`` then reach entry ``b``; ``(E, E)``."""
        diff = self.end_points[:, None, :] - self.entry_points[None, :, :]
        return self.lengths[:, None] + np.sqrt((diff ** 2).sum(-1))


@dataclass(frozen=True, eq=False)
class RoutingSolution:
    """Routes of a baseline.

    Attributes
    ----------
    routes : tuple of tuple of (int, int)
        Per robot, the ``(cluster_id, entry_row)`` served in order.
    route_costs : ndarray, shape ``(N,)``
        Exact closed-route costs.
    total, makespan : float
        Sum and maximum of ``route_costs``.
    objective : str
        ``min_sum`` or ``min_max``.
    method : str
        ``ortools`` or ``brute_force``.
    optimal : bool
        Proven optimal (brute force).
    status : str
    solve_seconds : float
    """

    routes: tuple
    route_costs: np.ndarray
    total: float
    makespan: float
    objective: str
    method: str
    optimal: bool
    status: str
    solve_seconds: float

    @property
    def value(self):
        """The objective's value: ``total`` or ``makespan``."""
        return self.total if self.objective == "min_sum" else self.makespan


def _solution(inst, routes, objective, method, optimal, status, seconds):
    costs = np.array([inst.route_cost(r, rt) for r, rt in enumerate(routes)])
    return RoutingSolution(tuple(tuple(rt) for rt in routes), costs, float(costs.sum()),
                           float(costs.max()), objective, method, optimal, status, seconds)


def _check_objective(objective):
    if objective not in OBJECTIVES:
        raise PlannerConfigError("objective", f"must be one of {OBJECTIVES}, got {objective!r}")


#: First-solution strategies tried in turn (each then improved by guided local search); the
#: GVRP's entry choice makes single starts get stuck (a min-max case 3 % above optimal).
DEFAULT_STRATEGIES = ("PATH_CHEAPEST_ARC", "GLOBAL_CHEAPEST_ARC", "LOCAL_CHEAPEST_INSERTION",
                      "SAVINGS")


def _cost_matrix(inst, use_all_robots):
    n = inst.n_robots
    nodes = n + inst.entry_points.shape[0]
    cost = np.zeros((nodes, nodes))
    d_out = np.sqrt(((inst.depots[:, None, :] - inst.entry_points[None]) ** 2).sum(-1))
    d_back = inst.lengths[:, None] + float(inst.closed) * np.sqrt(
        ((inst.end_points[:, None, :] - inst.depots[None]) ** 2).sum(-1))
    tr = inst.transfer()
    big = float(4.0 * (d_out.max() + d_back.max() + tr.max()) * (inst.n_clusters + 2))
    cost[:n, :n] = big
    # the empty route start_r -> end_r; a big cost makes every robot serve a cluster
    np.fill_diagonal(cost[:n, :n], big if use_all_robots else 0.0)
    cost[:n, n:] = d_out
    cost[n:, :n] = d_back
    same = inst.entry_cluster[:, None] == inst.entry_cluster[None, :]
    cost[n:, n:] = np.where(same, big, tr)
    return cost


def _solve_once(inst, matrix, vmax, objective, strategy, seconds, span_coefficient,
                use_all_robots, initial=None):
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = inst.n_robots
    manager = pywrapcp.RoutingIndexManager(len(matrix), n, list(range(n)), list(range(n)))
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix)
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    if use_all_robots:
        for r in range(n):
            routing.SetVehicleUsedWhenEmpty(True, r)   # so the empty arc's cost counts
    for k in range(inst.n_clusters):
        idx = [manager.NodeToIndex(n + int(i)) for i in np.flatnonzero(inst.entry_cluster == k)]
        routing.AddDisjunction(idx, -1, 1)        # kNoPenalty: mandatory, exactly one entry
    if objective == "min_max":
        routing.AddDimension(transit, 0, vmax * (inst.n_clusters + 2), True, "dist")
        routing.GetDimensionOrDie("dist").SetGlobalSpanCostCoefficient(int(span_coefficient))
    params = pywrapcp.DefaultRoutingSearchParameters()
    if strategy != "INITIAL":
        params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy,
                                                 strategy)
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(max(1, int(round(seconds * 1000))))
    if strategy == "INITIAL":
        routing.CloseModelWithParameters(params)
        start = routing.ReadAssignmentFromRoutes(
            [[manager.NodeToIndex(x) for x in rt] for rt in initial], True)
        if start is None:
            logger.warning("OR-Tools could not read the initial routes back within %.3f s "
                           "(status %s); they are kept as they are", seconds, routing.status())
            return None
        sol = routing.SolveFromAssignmentWithParameters(start, params)
    else:
        sol = routing.SolveWithParameters(params)
    if sol is None:
        logger.info("OR-Tools %s: no solution (status %s)", strategy, routing.status())
        return None
    routes = []
    for r in range(n):
        i, rt = sol.Value(routing.NextVar(routing.Start(r))), []
        while not routing.IsEnd(i):
            node = manager.IndexToNode(i) - n
            rt.append((int(inst.cluster_ids[inst.entry_cluster[node]]), int(inst.entry_row[node])))
            i = sol.Value(routing.NextVar(i))
        routes.append(rt)
    served = sorted(c for rt in routes for c, _ in rt)
    if served != sorted(int(c) for c in inst.cluster_ids):
        raise SolverError("OR-Tools routes do not serve every cluster exactly once")
    return routes, f"{strategy}: status {routing.status()}"


def solve_ortools(instance, objective="min_sum", time_limit=10.0, scale=1000.0,
                  span_coefficient=100, use_all_robots=False, strategies=DEFAULT_STRATEGIES,
                  initial_routes=None, prune=True):
    """Multi-vehicle routing over the clusters with OR-Tools (GVRP model of the module doc).

    Parameters
    ----------
    instance : RoutingInstance
    objective : {"min_sum", "min_max"}
        ``min_max`` adds a distance dimension whose global span cost (coefficient
        ``span_coefficient`` times the arc cost) dominates the objective.
    time_limit : float
        Total seconds, split evenly over ``strategies``.
    scale : float
        Integer arc cost = ``round(scale * cost)``.
    use_all_robots : bool
        Make every robot serve at least one cluster (the auction deploys every robot while
        there are free clusters): the empty route costs more than any solution; ``P >= N``.
    strategies : sequence of str
        OR-Tools ``FirstSolutionStrategy`` names; each start is improved by guided local
        search; the best result (exact cost; ties: the sum) is returned.
    initial_routes : sequence of sequences of (cluster_id, entry_row), optional
        A known solution (e.g. the auction's routes) used as one more start (warm start) and
        kept as a candidate itself, so the result is never worse than it, however short
        ``time_limit`` or slow the machine. Every cluster exactly once.
    prune : bool
        Solve on the undominated entries only (:meth:`RoutingInstance.pruned`; exact).

    Returns
    -------
    RoutingSolution

    Raises
    ------
    SolverError
        If OR-Tools finds no solution within the time limit.
    """
    _check_objective(objective)
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit) and time_limit > 0):
        raise PlannerConfigError("time_limit", f"must be > 0 seconds, got {time_limit!r}")
    strategies = tuple(strategies)
    if not strategies:
        raise PlannerConfigError("strategies", "need at least one first-solution strategy")
    inst = instance
    if use_all_robots and inst.n_clusters < inst.n_robots:
        raise PlannerConfigError("use_all_robots", f"{inst.n_robots} robots but "
                                 f"{inst.n_clusters} clusters")
    t0 = time.perf_counter()
    red, dominator = inst.pruned() if prune else (inst, np.arange(inst.entry_points.shape[0]))
    starts = list(strategies)
    initial = None
    if initial_routes is not None:
        initial = _initial_nodes(inst, initial_routes, dominator)
        starts.append("INITIAL")
    icost = np.rint(_cost_matrix(red, use_all_robots) * scale).astype(np.int64)
    vmax = int(icost.max())
    if vmax * (red.n_clusters + 2) * max(1, span_coefficient) > 2 ** 62:
        raise PlannerConfigError("scale", "too large for 64-bit costs; lower it")
    matrix = icost.tolist()
    # the given routes are a solution in their own right: OR-Tools can run out of its time
    # before it has even read them back (ReadAssignmentFromRoutes runs a search under the
    # same limit, so a loaded machine fails it), and "never worse than the warm start" must
    # not depend on the machine's speed
    best = (None if initial_routes is None else
            _solution(inst, [list(rt) for rt in initial_routes], objective, "ortools", False,
                      "INITIAL: the given routes", 0.0))
    for strategy in starts:
        got = _solve_once(red, matrix, vmax, objective, strategy, time_limit / len(starts),
                          span_coefficient, use_all_robots, initial)
        if got is None:
            continue
        sol = _solution(inst, got[0], objective, "ortools", False, got[1], 0.0)
        if best is None or sol.value < best.value - 1e-9 or (
                sol.value <= best.value + 1e-9 and sol.total < best.total):
            best = sol
    if best is None:
        raise SolverError(f"OR-Tools found no route within {time_limit} s")
    return RoutingSolution(best.routes, best.route_costs, best.total, best.makespan, objective,
                           "ortools", False, best.status, time.perf_counter() - t0)


def _initial_nodes(inst, routes, dominator):
    """Node numbers (of the pruned model) of ``routes`` given as (cluster_id, entry_row)."""
    if len(routes) != inst.n_robots:
        raise PlannerConfigError("initial_routes", f"need {inst.n_robots} routes, got {len(routes)}")
    seen = sorted(int(c) for rt in routes for c, _ in rt)
    if seen != sorted(int(c) for c in inst.cluster_ids):
        raise PlannerConfigError("initial_routes", "must serve every cluster exactly once")
    return [[inst.n_robots + int(dominator[inst.entry_node(c, j)]) for c, j in rt]
            for rt in routes]


def _held_karp(inst, robot, tr):
    """Best closed route of ``robot`` for every subset: costs ``(2^P,)`` and back-pointers."""
    P, E = inst.n_clusters, inst.entry_points.shape[0]
    full = 1 << P
    bit = 1 << inst.entry_cluster                      # (E,)
    depot = inst.depots[robot]
    f = np.full((full, E), np.inf)
    back = np.full((full, E), -1, np.int64)
    f[bit, np.arange(E)] = np.linalg.norm(inst.entry_points - depot, axis=1) + inst.lengths
    home = np.linalg.norm(inst.end_points - depot, axis=1) * float(inst.closed)
    best = np.full(full, np.inf)
    last = np.full(full, -1, np.int64)
    best[0] = 0.0
    members = [np.flatnonzero(inst.entry_cluster == k) for k in range(P)]
    for s in range(1, full):
        row = f[s]
        fin = np.isfinite(row)
        if not fin.any():
            continue
        tot = row + home
        a = int(np.argmin(tot))
        best[s], last[s] = tot[a], a
        # transfer from a finished entry a to entry b (b, without its L, is added by tr)
        g = row[fin, None] + (tr[fin] - inst.lengths[fin, None])
        src = np.flatnonzero(fin)
        for k in range(P):
            if s >> k & 1:
                continue
            cols = members[k]
            sub = g[:, cols] + inst.lengths[cols]
            arg = np.argmin(sub, axis=0)
            val = sub[arg, np.arange(cols.size)]
            t = s | (1 << k)
            better = val < f[t, cols]
            f[t, cols[better]] = val[better]
            back[t, cols[better]] = src[arg[better]]
    return best, last, back


def _route_from(inst, s, last, back):
    out, e = [], int(last[s])
    while s and e >= 0:
        out.append(e)
        prev = int(back[s, e])
        s &= ~(1 << int(inst.entry_cluster[e]))
        e = prev
    return [(int(inst.cluster_ids[inst.entry_cluster[x]]), int(inst.entry_row[x]))
            for x in reversed(out)]


def brute_force(instance, objective="min_sum"):
    """Exact optimum of the GVRP model by dynamic programming over subsets.

    Raises
    ------
    PlannerConfigError
        ``"instance"`` if it has more than :data:`MAX_BRUTE_CLUSTERS` clusters or
        :data:`MAX_BRUTE_ROBOTS` robots.
    """
    _check_objective(objective)
    inst = instance
    P, N = inst.n_clusters, inst.n_robots
    if P > MAX_BRUTE_CLUSTERS or N > MAX_BRUTE_ROBOTS:
        raise PlannerConfigError("instance", f"brute force is limited to {MAX_BRUTE_CLUSTERS} "
                                 f"clusters and {MAX_BRUTE_ROBOTS} robots, got {P} and {N}")
    t0 = time.perf_counter()
    tr = inst.transfer()
    per = [_held_karp(inst, r, tr) for r in range(N)]
    full = 1 << P
    comb = np.maximum if objective == "min_max" else np.add
    value = per[0][0].copy()
    choice = [np.arange(full)]                        # subset given to robot 0
    for r in range(1, N):
        c = per[r][0]
        new = np.full(full, np.inf)
        pick = np.zeros(full, np.int64)
        for s in range(full):
            t = s
            while True:                               # t = subset for robot r
                v = comb(value[s & ~t], c[t])
                if v < new[s]:
                    new[s], pick[s] = v, t
                if t == 0:
                    break
                t = (t - 1) & s
        value = new
        choice.append(pick)
    s = full - 1
    subsets = [0] * N
    for r in range(N - 1, 0, -1):
        subsets[r] = int(choice[r][s])
        s &= ~subsets[r]
    subsets[0] = s
    routes = [_route_from(inst, subsets[r], per[r][1], per[r][2]) if subsets[r] else []
              for r in range(N)]
    return _solution(inst, routes, objective, "brute_force", True, "optimal",
                     time.perf_counter() - t0)
