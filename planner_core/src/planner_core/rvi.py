"""ε-δ Reduced Value Iteration (Atanasov, Le Ny, Daniilidis & Pappas, ICRA 2014): §VI-B baseline.

Model
-----
* Candidate poses: the union of the landmarks' local pose spaces (``positions (N, d)``);
  the robot is fully actuated, so every step may go to any candidate pose (as the local
  DP's actions), travelling the Euclidean distance ``ψ``.
* One plan senses one *selected* landmark ``ℓ``: the robot moves to a pose ``w`` and
  observes ``ℓ`` directly with the stereo covariance ``Q_ℓ(w)`` (rig pointed at the prior
  mean); the covariance follows the Riccati (KF) map ``Σ' = (Σ^-1 + Q^-1)^-1``, evaluated in
  information form with closed-form symmetric inverses (it agrees with the Joseph form of
  :func:`planner_core.kalman.covariance_update` to rounding), ``Σ' = Σ`` where ``ℓ`` is not
  visible (outside the image, too small a disparity, or outside the optional range band).
* Cost of a plan of horizon ``T``: ``J = Σ_{t=1..T} [g(Σ_t) + λ ψ(w_{t-1}, w_t)]`` with
  ``g = trace`` (default) or ``log det`` and travel weight ``λ = travel_weight >= 0``. The
  other landmarks' covariances do not change during a plan, so they add a constant and are
  left out.

Search (:func:`rvi_search`)
---------------------------
Forward value iteration over the tree of nodes ``(w, Σ, a)`` (``a`` = cost so far). At
every step all retained nodes are expanded over all poses; the children are sorted by
``a`` (then pose, then parent) and pruned in that order: a child is dropped if it is
**ε-algebraically redundant** with respect to the already retained children whose poses are
within ``δ`` (δ-crossing), i.e. if ``Σ + εI ⪰ Σ_j α_j Σ_j`` for some ``α >= 0``,
``Σ α = 1`` (:func:`algebraic_redundancy`, a real LMI feasibility test). The plan is the
leaf of least ``a`` traced back to the root.

* ``ε = δ = 0``: only nodes at the same position are compared and only exactly dominated
  ones are dropped, which never loses the optimum: the Riccati map is monotone and concave
  and ``g`` is monotone and concave, so ``Σ_i ⪰ Σ α_j Σ_j`` implies that every continuation
  of ``i`` costs at least the ``α``-average of the same continuation of the ``j`` (same
  poses, so same travel); since retained nodes were processed first, ``a_j <= a_i`` too.
  This is exact forward value iteration (checked against exhaustive search in the tests).
* ``ε = δ = inf``: every child after the best one is redundant: greedy (one node per step).

The §VI-B mission (nearest landmark, receding horizon, threshold switching) is in
:mod:`planner_core.rvi_mission`.

Resources
---------
One step of the search holds every child of the retained nodes: ``P × N`` covariances
(``N`` candidate poses). :func:`rvi_search` refuses a step whose children would exceed
``max_children`` or whose estimated size (:func:`step_bytes`) would exceed
``memory_budget`` bytes, with a :class:`SolverError` naming the step, so that a horizon
sweep stops where the paper's implementation ran out of memory instead of swapping.
"""
import time
import tracemalloc
from dataclasses import dataclass, field

import numpy as np

from .errors import PlannerConfigError, SolverError
from .rvi_redundancy import LMI_TOL, Redundancy, algebraic_redundancy, dominated_by, game_value
from .smallsym import inverse_spd
from .stereo import measurement_covariance, planar_block

__all__ = ["RviProblem", "Redundancy", "RviSearchResult", "algebraic_redundancy", "game_value",
           "build_rvi_problem", "rvi_search", "cost_of", "step_bytes"]


#: Default cap on the children generated in one step (the "out of memory" of the paper).
MAX_CHILDREN = 2_000_000
COSTS = ("trace", "logdet", "rms")


def cost_of(sigmas, cost="trace"):
    """``g(Σ)`` of covariances ``(..., n, n)``; returns ``(...)``.

    ``"trace"``: ``tr Σ`` (length²); ``"logdet"``: ``log det Σ``; ``"rms"``: ``sqrt(tr Σ)``
    (length, the unit of eq. 1a, whose square root "compares equal units"). All three are
    monotone and concave in ``Σ``, which the pruning argument needs.
    """
    s = np.asarray(sigmas, dtype=float)
    if cost == "trace":
        return np.trace(s, axis1=-2, axis2=-1)
    if cost == "rms":
        return np.sqrt(np.maximum(np.trace(s, axis1=-2, axis2=-1), 0.0))
    if cost == "logdet":
        return np.linalg.slogdet(s)[1]
    raise PlannerConfigError("cost", f"must be one of {COSTS}, got {cost!r}")


@dataclass(frozen=True, eq=False)
class RviProblem:
    """Candidate poses, measurement covariances and costs of the RVI baseline.

    Attributes
    ----------
    positions : ndarray, shape ``(N, d)``
        Candidate robot positions (world frame, scenario length unit).
    q : ndarray, shape ``(M, N, n, n)``
        Measurement covariance of landmark ``i`` from pose ``w`` (NaN where not visible).
    visible : ndarray of bool, shape ``(M, N)``
    prior_covs : ndarray, shape ``(M, n, n)``
    landmarks : ndarray, shape ``(M, d)``
        Prior means (first d coordinates), for the nearest-landmark rule.
    threshold : float
        A landmark is finished when ``λ_max(Σ) < threshold`` (length unit squared).
    travel_weight : float
        ``λ >= 0``: cost per unit of travel (cost unit per length unit).
    cost : str
        ``"trace"``, ``"logdet"`` or ``"rms"`` (:func:`cost_of`).
    owners : ndarray of int, shape ``(N,)``, optional
        Landmark whose local pose space each candidate pose comes from (-1: none); used by
        the mission's ``candidates="selected"``.
    """

    positions: np.ndarray
    q: np.ndarray
    visible: np.ndarray
    prior_covs: np.ndarray
    landmarks: np.ndarray
    threshold: float
    travel_weight: float = 0.0
    cost: str = "trace"
    distances: np.ndarray = field(default=None, repr=False)
    owners: np.ndarray = None

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=float)
        if pos.ndim != 2 or pos.shape[0] < 1 or not np.all(np.isfinite(pos)):
            raise PlannerConfigError("positions", f"must be a finite (N, d) array, got {pos.shape}")
        q = np.asarray(self.q, dtype=float)
        vis = np.asarray(self.visible, dtype=bool)
        if q.ndim != 4 or q.shape[1] != pos.shape[0] or q.shape[2] != q.shape[3]:
            raise PlannerConfigError("q", f"must have shape (M, {pos.shape[0]}, n, n), "
                                          f"got {q.shape}")
        m, n = q.shape[0], q.shape[2]
        if vis.shape != (m, pos.shape[0]):
            raise PlannerConfigError("visible", f"must have shape {(m, pos.shape[0])}")
        if not np.all(np.isfinite(q[vis])):
            raise PlannerConfigError("q", "must be finite where visible")
        if vis.any() and np.min(np.linalg.eigvalsh(q[vis])) <= 0:
            raise PlannerConfigError("q", "must be positive definite where visible")
        prior = np.asarray(self.prior_covs, dtype=float)
        if prior.shape != (m, n, n) or not np.all(np.isfinite(prior)) \
                or np.min(np.linalg.eigvalsh(prior)) <= 0:
            raise PlannerConfigError("prior_covs", f"must be {m} finite SPD ({n}, {n}) matrices")
        lm = np.asarray(self.landmarks, dtype=float)
        if lm.shape != (m, pos.shape[1]) or not np.all(np.isfinite(lm)):
            raise PlannerConfigError("landmarks", f"must be a finite ({m}, {pos.shape[1]}) array")
        for name, lo_ok in (("threshold", lambda v: v > 0), ("travel_weight", lambda v: v >= 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not np.isfinite(v) or not lo_ok(v):
                bound = "> 0" if name == "threshold" else ">= 0"
                raise PlannerConfigError(name, f"must be a finite number {bound}, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.cost not in COSTS:
            raise PlannerConfigError("cost", f"must be one of {COSTS}, got {self.cost!r}")
        own = np.full(pos.shape[0], -1, dtype=np.intp) if self.owners is None \
            else np.asarray(self.owners)
        if own.shape != (pos.shape[0],) or not np.issubdtype(own.dtype, np.integer) \
                or own.min(initial=0) < -1 or own.max(initial=-1) >= m:
            raise PlannerConfigError("owners", f"must be {pos.shape[0]} landmark indices or -1")
        diff = pos[:, None, :] - pos[None, :, :]
        for name, arr in (("positions", pos), ("q", q), ("visible", vis), ("prior_covs", prior),
                          ("landmarks", lm), ("distances", np.sqrt(np.sum(diff * diff, -1))),
                          ("owners", own.astype(np.intp))):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n_poses(self):
        return self.positions.shape[0]

    @property
    def n_landmarks(self):
        return self.q.shape[0]


def build_rvi_problem(pose_spaces, prior_means, prior_covs, camera, pixel_cov, threshold,
                      travel_weight=0.0, cost="trace", planar=None, range_band=None):
    """RVI problem over the union of local pose spaces (stereo model of :mod:`stereo`).

    Parameters
    ----------
    pose_spaces : list of PoseSpace
        One per landmark (same dimension d); their positions are stacked in order.
    prior_means : array_like, shape ``(M, 3)``
        3-D prior means (the rig looks at them).
    prior_covs : array_like, shape ``(M, n, n)``
    camera : StereoCamera
    pixel_cov : array_like, shape ``(3, 3)``
        Pixel covariance, px^2.
    threshold, travel_weight, cost
        See :class:`RviProblem`.
    planar : bool, optional
        Planar block of Q (n = 2); default ``d == 2``.
    range_band : array_like, shape ``(2,)`` or ``(M, 2)``, optional
        Only observe landmark ``i`` from rig positions whose distance to its prior mean is in
        ``[lo, hi]`` (one band for all, or one per landmark; e.g. the ranges of the local
        pose spaces, so that RVI senses under the same stand-off as the local DPs).
        Default: stereo visibility only.

    Returns
    -------
    RviProblem
    """
    spaces = list(pose_spaces)
    means = np.asarray(prior_means, dtype=float).reshape(-1, 3)
    if not spaces or len(spaces) != len(means):
        raise PlannerConfigError("pose_spaces", f"need one pose space per landmark ({len(means)})")
    d = spaces[0].d
    if any(ps.d != d for ps in spaces):
        raise PlannerConfigError("pose_spaces", "must all have the same dimension")
    planar = d == 2 if planar is None else bool(planar)
    positions = np.concatenate([ps.positions for ps in spaces])
    cams = np.concatenate([ps.camera_positions() for ps in spaces])
    qs, vis = [], []
    band = None
    if range_band is not None:
        try:
            band = np.broadcast_to(np.asarray(range_band, dtype=float), (len(means), 2))
        except (TypeError, ValueError):
            raise PlannerConfigError("range_band", f"must have shape (2,) or ({len(means)}, 2), "
                                                   f"got {range_band!r}") from None
        if not (np.all(np.isfinite(band)) and np.all(band[:, 0] >= 0)
                and np.all(band[:, 0] <= band[:, 1])):
            raise PlannerConfigError("range_band", f"need finite 0 <= lo <= hi, got {range_band!r}")
    for i, mean in enumerate(means):
        q, v = measurement_covariance(camera, cams, mean, pixel_cov)
        if band is not None:
            lo, hi = band[i]
            rng = np.linalg.norm(cams - mean, axis=1)
            v = v & (rng >= lo * (1 - 1e-9)) & (rng <= hi * (1 + 1e-9))
            q = np.where(v[:, None, None], q, np.nan)
        qs.append(planar_block(q) if planar else q)
        vis.append(v)
    owners = np.concatenate([np.full(ps.size, i, dtype=np.intp) for i, ps in enumerate(spaces)])
    return RviProblem(positions, np.array(qs), np.array(vis), prior_covs, means[:, :d],
                      threshold, travel_weight, cost, owners=owners)


@dataclass(frozen=True)
class RviSearchResult:
    """One ε-δ RVI plan.

    Attributes
    ----------
    poses : ndarray of int, shape ``(T + 1,)``
        Start pose then the planned poses.
    covs : ndarray, shape ``(T + 1, n, n)``
        Covariance of the selected landmark after each step (``covs[0]`` = start).
    cost : float
        ``J`` of the plan.
    retained : tuple of int
        Nodes kept at every step ``1..T``.
    n_nodes : int
        Tree nodes kept over all steps (``sum(retained)`` + root).
    n_expanded : int
        Children generated (Riccati updates).
    n_lmi : int
        Multi-node LMI tests that needed the LP.
    seconds : float
        Wall time of the search, s.
    peak_bytes : int
        tracemalloc peak during the search (0 if not measured).
    """

    poses: np.ndarray
    covs: np.ndarray
    cost: float
    retained: tuple
    n_nodes: int
    n_expanded: int
    n_lmi: int
    seconds: float
    peak_bytes: int


def _check_search_args(problem, landmark, start_pose, start_cov, horizon, epsilon, delta):
    if not isinstance(problem, RviProblem):
        raise PlannerConfigError("problem", "must be an RviProblem")
    for name, v, hi in (("landmark", landmark, problem.n_landmarks),
                        ("start_pose", start_pose, problem.n_poses)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v < hi:
            raise PlannerConfigError(name, f"must be an integer in [0, {hi}), got {v!r}")
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise PlannerConfigError("horizon", f"must be an integer >= 1, got {horizon!r}")
    for name, v in (("epsilon", epsilon), ("delta", delta)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or np.isnan(v) or v < 0:
            raise PlannerConfigError(name, f"must be a number >= 0 (inf allowed), got {v!r}")
    n = problem.q.shape[2]
    sig = problem.prior_covs[landmark] if start_cov is None else np.asarray(start_cov, float)
    if sig.shape != (n, n) or not np.all(np.isfinite(sig)) or np.min(np.linalg.eigvalsh(sig)) <= 0:
        raise PlannerConfigError("start_cov", f"must be a finite SPD ({n}, {n}) matrix")
    return sig


def step_bytes(n_parents, n_candidates, n):
    """Estimated bytes one search step holds for ``n_parents × n_candidates`` children.

    Per child: its covariance twice (the repeated parent and the update, ``2 n²`` floats),
    pose, parent, cost, sort order and cost rank (5 words), and the pruning's rank copies
    (``n²`` floats + 3 words); measured peaks (tracemalloc) are within 20 % of it.
    """
    return int(n_parents) * int(n_candidates) * 8 * (3 * n * n + 8)


def _inv_sym(a):
    """Inverse of symmetric positive definite ``(..., n, n)`` (closed form for n = 2, 3)."""
    return inverse_spd(a) if a.shape[-1] in (2, 3) else np.linalg.inv(a)


def _next_alive(alive, ptr, chunk=4096):
    """First index ``>= ptr`` where ``alive`` is True, or -1."""
    while ptr < alive.size:
        hit = np.flatnonzero(alive[ptr:ptr + chunk])
        if hit.size:
            return ptr + int(hit[0])
        ptr += chunk
    return -1


def _prune(order, pose, sig, dist, epsilon, delta, lmi_tol):
    """Indices (into the children) retained by ε-δ pruning, in cost order, and the LP test count.

    Children are visited in ``order`` (increasing cost). When a child is retained, every
    later child within δ that it dominates alone (``Σ_c + εI ⪰ Σ_i``) is dropped at once
    (vectorized, only over the poses within δ); a visited child with at least two retained
    nodes within δ is tested with the full convex-combination LMI (:func:`algebraic_redundancy`).
    """
    n_c, n_w = order.size, dist.shape[0]
    pose_r, sig_r = pose[order], sig[order]          # everything by cost rank from here on
    alive = np.ones(n_c, dtype=bool)
    by_pose = np.argsort(pose_r, kind="stable")      # ranks grouped by pose, increasing rank
    starts = np.searchsorted(pose_r[by_pose], np.arange(n_w + 1))
    everywhere = bool(np.all(dist <= delta))
    ret = np.empty(n_c, dtype=np.intp)
    n_ret, n_lmi, ptr = 0, 0, 0
    while True:
        ptr = _next_alive(alive, ptr)
        if ptr < 0:
            break
        alive[ptr] = False
        if n_ret >= 2:
            near = ret[:n_ret][dist[pose_r[ret[:n_ret]], pose_r[ptr]] <= delta]
            if near.size >= 2:
                res = algebraic_redundancy(sig_r[ptr], sig_r[near], epsilon, lmi_tol)
                n_lmi += res.iterations > 0
                if res.redundant:
                    continue
        ret[n_ret] = ptr
        n_ret += 1
        if everywhere:
            cand = ptr + 1 + np.flatnonzero(alive[ptr + 1:])
        else:
            qs = np.flatnonzero(dist[pose_r[ptr]] <= delta)
            lo, hi = starts[qs], starts[qs + 1]
            lens = hi - lo
            idx = np.repeat(lo - np.cumsum(lens) + lens, lens) + np.arange(int(lens.sum()))
            cand = by_pose[idx]
            cand = cand[(cand > ptr) & alive[cand]]
        if cand.size:
            dom = dominated_by(sig_r[cand], sig_r[ptr], epsilon, lmi_tol)
            alive[cand[dom]] = False
    return order[ret[:n_ret]], n_lmi


def rvi_search(problem, landmark, start_pose, horizon, epsilon=0.0, delta=0.0, start_cov=None,
               lmi_tol=LMI_TOL, max_children=MAX_CHILDREN, measure_memory=True, candidates=None,
               memory_budget=None):
    """ε-δ reduced value iteration for one landmark from one start (see module docstring).

    Parameters
    ----------
    problem : RviProblem
    landmark : int
        Selected landmark (observed at every step).
    start_pose : int
        Index into ``problem.positions``.
    horizon : int
        ``T >= 1``.
    epsilon, delta : float
        ``>= 0`` (``inf`` allowed); ε in the covariance unit (length²), δ in length.
    start_cov : array_like, shape ``(n, n)``, optional
        Default: the landmark's prior.
    lmi_tol : float
        Relative tolerance of :func:`algebraic_redundancy`.
    max_children : int
        Raise SolverError if one step would generate more children.
    measure_memory : bool
        Track the tracemalloc peak (started here if not already tracing).
    candidates : array_like of int, optional
        Candidate poses of every step (default: all of ``problem.positions``).
    memory_budget : float, optional
        Bytes; raise SolverError before a step whose :func:`step_bytes` exceeds it.

    Returns
    -------
    RviSearchResult

    Raises
    ------
    PlannerConfigError
        Bad arguments (field named).
    SolverError
        The tree outgrows ``max_children`` or ``memory_budget`` (the resource limit of the
        paper's implementation).
    """
    sig0 = _check_search_args(problem, landmark, start_pose, start_cov, horizon, epsilon, delta)
    if candidates is None:
        cand = np.arange(problem.n_poses)
    else:
        cand = np.unique(np.asarray(candidates, dtype=np.intp).reshape(-1))
        if cand.size == 0 or cand[0] < 0 or cand[-1] >= problem.n_poses:
            raise PlannerConfigError("candidates", f"must be pose indices in [0, {problem.n_poses})")
    if memory_budget is not None and not (np.isfinite(memory_budget) and memory_budget > 0):
        raise PlannerConfigError("memory_budget", f"must be a positive number of bytes, got "
                                                  f"{memory_budget!r}")
    started = measure_memory and not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    if measure_memory:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    try:
        q, vis, dist = problem.q[landmark][cand], problem.visible[landmark][cand], problem.distances
        n_w, n = cand.size, sig0.shape[0]
        vis_idx = np.flatnonzero(vis)
        q_inv = _inv_sym(q[vis_idx])
        lam = problem.travel_weight
        levels = [(np.array([start_pose]), np.array([-1]), sig0[None], np.zeros(1))]
        retained, n_exp, n_lmi = [], 0, 0
        for t in range(1, horizon + 1):
            p_pose, _, p_sig, p_cost = levels[-1]
            n_par = p_pose.size
            if n_par * n_w > max_children:
                raise SolverError(f"RVI step {t}: {n_par} nodes x {n_w} poses = {n_par * n_w} "
                                  f"children exceed max_children = {max_children}")
            if memory_budget is not None and step_bytes(n_par, n_w, n) > memory_budget:
                raise SolverError(f"RVI step {t}: {n_par} nodes x {n_w} poses need about "
                                  f"{step_bytes(n_par, n_w, n) / 2 ** 30:.2f} GiB, over the memory "
                                  f"budget of {memory_budget / 2 ** 30:.2f} GiB")
            sig = np.repeat(p_sig[:, None], n_w, axis=1)               # (P, N, n, n)
            if vis_idx.size:                  # information form: (Σ^-1 + Q^-1)^-1
                sig[:, vis_idx] = _inv_sym(_inv_sym(p_sig)[:, None] + q_inv[None])
            sig = sig.reshape(-1, n, n)
            pose = np.tile(cand, n_par)
            parent = np.repeat(np.arange(n_par), n_w)
            cost = (p_cost[:, None] + lam * dist[p_pose][:, cand]).reshape(-1) \
                + cost_of(sig, problem.cost)
            n_exp += cost.size
            order = np.lexsort((parent, pose, cost))
            keep, k_lmi = _prune(order, pose, sig, dist, epsilon, delta, lmi_tol)
            n_lmi += k_lmi
            levels.append((pose[keep], parent[keep], sig[keep], cost[keep]))
            retained.append(int(keep.size))
            del sig, pose, parent, cost, order
        leaf = int(np.argmin(levels[-1][3]))               # ties: first in cost order
        best_cost = float(levels[-1][3][leaf])
        poses, covs = [], []
        for t in range(horizon, -1, -1):
            lv = levels[t]
            poses.append(int(lv[0][leaf]))
            covs.append(lv[2][leaf])
            leaf = int(lv[1][leaf])
        peak = tracemalloc.get_traced_memory()[1] - base if measure_memory else 0
    finally:
        if started:
            tracemalloc.stop()
    seconds = time.perf_counter() - t0
    return RviSearchResult(np.array(poses[::-1]), np.array(covs[::-1]), best_cost, tuple(retained),
                           1 + sum(retained), n_exp, n_lmi, seconds, int(max(peak, 0)))
