"""Cluster DP of §IV: optimal sequencing of local optimal policies inside one cluster.

Model
-----
A cluster has ``M`` landmarks, each with a solved local DP (:class:`LocalSolution`).

* **Entry points** ``E_i`` of landmark ``i`` are the states ``(p, Σ_{i,0})`` with ``p`` in
  ``pose_space.boundary`` (index ``j`` = position in that array). A cluster entry point that
  is not a local entry point is added as an extra *start-only* entry (never a switch target).
* **Φ*k tables** (eq. 9): the rollout of the local optimal policy from every entry, until it
  reaches its absorbing state after ``K_ij <= k_bound`` steps (Prop. IV.1). Tables depend
  only on the local solution up to translation, so they are cached by a content key
  (:class:`PhiTableCache`) and shared between identical or translated local spaces.
* **Cluster state** ``(v, i, j, k)`` (eq. 10): ``v`` is the bitmask of landmarks still to
  be sensed (bit ``i`` = landmark ``i``), ``i`` the landmark being sensed (always ``v_i = 1``),
  ``j`` its entry, ``k`` the steps spent following its local policy (``0..K_ij``).
* **Actions** (eq. 11): *continue* ``u_i``: reward ``R(Φ*k(s_j), μ*(Φ*k(s_j)))`` (the rollout
  reward, eq. 3, undiscounted), next ``(v, i, j, k+1)``; at ``k = K_ij`` the local state is
  absorbing, continuing is a zero-reward self-loop. *Switch* ``u_ℓ`` for ``ℓ ≠ i`` with
  ``v_ℓ = 1``: reward ``-ρ ψ`` with ``ψ`` the Euclidean distance from the current position to
  the nearest entry point ``j'`` of ``E_ℓ`` (ties within ``TIE_RTOL·(1 + extent)``: lowest
  ``j'``, so that symmetric layouts do not depend on rounding), next ``(v - {i}, ℓ, j', 0)``.
  Every step is discounted by ``γ``. Switches to landmarks already left (``v_ℓ = 0``) are not
  offered: they could not gain sensing reward (the paper's R_C) and are pure detours, so each
  landmark is sensed in at most one contiguous visit. (A detour could only pay by landing on
  a better entry point of the next landmark; :mod:`planner_core.cluster_revisits` bounds
  that gain from above by a relaxed DP that may enter any entry point.)

Running objective
-----------------
With local solutions solved for the running objective (``LocalSolution.objective ==
"running"``, see :mod:`planner_core.local_dp`) every step costs the uncertainty left in
*every* landmark of the cluster (eq. 1a sums over all of them): the current landmark's own
cost is in its local reward; each landmark still to be sensed costs ``C_ℓ = (1 - ρ)
sqrt(tr Π_C(Σ_ℓ,0))`` per step (so a continue or switch step from ``(v, i, ·, ·)`` is
charged ``Σ_{ℓ ∈ v, ℓ ≠ i} C_ℓ``); a landmark that is left keeps its believed remaining
cost forever, charged once when it is left (``c_ik / (1 - γ)``, ``c_ik`` the cost at its
local state ``Φ*k``). Staying at an absorbed state is worth the perpetuity of what is
left instead of 0. With the paper's objective all these terms are 0 and the model is the
one above.

Exactness
---------
Switching removes ``i`` from ``v`` (strictly decreasing popcount) and continuing increases
``k`` up to ``K_ij``, so the state graph is acyclic apart from the zero-reward self-loops at
``k = K_ij``. Hence backward induction — masks in increasing popcount, ``k`` decreasing —
computes the Bellman fixed point exactly: with ``S`` the best switch value,
``V(v,i,j,k) = max(r_k + γ V(v,i,j,k+1), S_k)`` for ``k < K_ij`` and, at the self-loop,
``V = max(r_K + γ V, S)`` whose unique solution for ``γ < 1`` is ``max(r_K / (1 - γ), S)``
(``max(0, S)`` for the paper's objective, where ``r_K = 0``). Since the Bellman
operator is a ``γ``-contraction its fixed point is unique, so this *is* the limit of value
iteration (no tolerance involved).

Stopping rule
-------------
Following the optimal policy, the robot continues when ``r_k + γ V_{k+1} >= S_k`` (ties
favour sensing), otherwise it switches to the best ``ℓ`` (ties: lowest ``ℓ``). It is done
with the cluster at the first state with ``k = K_ij`` (current landmark finished: continuing
gains nothing) where no switch has positive value (``S <= 0``: every remaining landmark is
not worth its travel, or none remains). Remaining landmarks with ``S <= 0`` are skipped.

Cost is ``O(2^M · M · (|U| M + |E| K))`` time (``U`` = poses visited by the rollouts) and
``O(2^M · M · |E|)`` memory: only ``V(v, i, j, 0)`` is stored; values at ``k > 0`` are
recomputed on demand for one ``(v, i, j)`` when trajectories are extracted.
"""
import hashlib
import itertools
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .clustering import cluster_entry_points
from .errors import PlannerConfigError, SolverError

logger = logging.getLogger(__name__)

#: Largest cluster accepted (the value table has 2^M · M · |E| entries).
MAX_LANDMARKS = 16
#: Distances to entry points within this fraction of (1 + cluster extent) count as ties.
TIE_RTOL = 1e-9
#: Elements per gather block in the vectorized sweep (bounds temporary memory, ~16 MB).
_BLOCK = 1 << 21


@dataclass(frozen=True)
class PhiTable:
    """Φ*k rollouts (eq. 9) of one local solution from a set of start poses.

    Attributes
    ----------
    key : str
        Content key (hex digest) shared by identical / translated local solutions.
    start_poses : ndarray of int, shape ``(S,)``
        Local pose index of each start state ``(p, Σ_0)``.
    poses : ndarray of int, shape ``(S, K + 1)``
        ``poses[j, k]`` = pose of Φ*k(s_j); padded with the absorbing pose after ``steps[j]``.
    rewards : ndarray of float, shape ``(S, K)``
        Undiscounted local reward (eq. 3) of the step ``k -> k+1``; 0 after ``steps[j]``.
    steps : ndarray of int, shape ``(S,)``
        ``K_ij``: steps until the local state is absorbing.
    observed : ndarray of bool, shape ``(S, K + 1)``
        Whether a measurement is taken on arriving at ``poses[j, k]`` (``1 <= k <= K_ij``):
        always, unless the local solution has a ``visible`` (N_W,) array saying the landmark
        is not visible from that pose. False at ``k = 0`` and after ``K_ij``.
    costs : ndarray of float, shape ``(S, K + 1)``
        Running objective only (zeros otherwise): ``(1 - ρ) sqrt(tr Σ)`` of the believed
        local state of Φ*k (padded with the absorbing state's). For the running objective
        the rewards after ``steps[j]`` are ``-costs[j, K_ij]`` (the absorbing self-loop).
    """

    key: str
    start_poses: np.ndarray
    poses: np.ndarray
    rewards: np.ndarray
    steps: np.ndarray
    observed: np.ndarray
    costs: np.ndarray = None


class PhiTableCache:
    """Caller-owned cache of Φ*k rollouts, keyed by local-solution content.

    Identical local solutions, or copies whose pose space is translated, have the same key
    (policy, covariance transitions, rewards, prior index, bound and pose geometry relative
    to the first pose), so their rollouts are computed once. Pass one instance to several
    :func:`solve_cluster` calls to share rollouts across clusters.

    Attributes
    ----------
    n_built : int
        Distinct local solutions (keys) whose rollouts were computed.
    n_rollouts : int
        Local rollouts run.
    n_hits : int
        Tables assembled entirely from cached rollouts.
    """

    def __init__(self):
        self._rollouts = {}
        self._keys = {}
        self.n_built = 0
        self.n_rollouts = 0
        self.n_hits = 0

    def key(self, sol):
        """Content key (hex digest) of a local solution."""
        cached = self._keys.get(id(sol))
        if cached is not None and cached[0] is sol:
            return cached[1]
        pos = np.asarray(sol.pose_space.positions, dtype=float)
        scale = max(1.0, float(np.max(np.ptp(pos, axis=0))))
        h = hashlib.blake2b(digest_size=16)
        h.update(np.ascontiguousarray(np.round((pos - pos[0]) / scale, 9) + 0.0).tobytes())
        for arr in (sol.policy, sol.next_cov):
            h.update(np.ascontiguousarray(arr, dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(sol.info_reward, dtype=float).tobytes())
        h.update(np.ascontiguousarray(_visible(sol), dtype=bool).tobytes())
        h.update(repr((pos.shape, np.shape(sol.policy), int(sol.prior_index), int(sol.k_bound),
                       float(sol.rho), float(sol.gamma), _objective(sol),
                       getattr(sol, "observe", "destination"))).encode())
        digest = h.hexdigest()
        self._keys[id(sol)] = (sol, digest)
        return digest

    def table(self, sol, start_poses):
        """:class:`PhiTable` of ``sol`` from ``start_poses`` (each rollout run once per key)."""
        start_poses = np.array(start_poses, dtype=np.intp)
        key = self.key(sol)
        store = self._rollouts.get(key)
        if store is None:
            store = self._rollouts[key] = {}
            self.n_built += 1
        missing = [int(w) for w in start_poses if int(w) not in store]
        if not missing:
            self.n_hits += 1
        for w in missing:
            store[w] = _rollout(sol, w)
            self.n_rollouts += 1
        return _assemble(key, start_poses, [store[int(w)] for w in start_poses], _visible(sol),
                         _objective(sol) == "running")


def _objective(sol):
    """Objective a local solution was solved for (``"paper"`` unless it says otherwise)."""
    return getattr(sol, "objective", "paper")


def _visible(sol):
    """Per-pose visibility of the landmark (optional ``visible`` attribute; default all)."""
    n_w = np.asarray(sol.pose_space.positions).shape[0]
    vis = getattr(sol, "visible", None)
    if vis is None:
        return np.ones(n_w, dtype=bool)
    vis = np.asarray(vis)
    if vis.shape != (n_w,) or vis.dtype != bool:
        raise PlannerConfigError("local_solutions.visible", f"must be a ({n_w},) bool array")
    return vis


def _rollout(sol, w):
    """(poses (k+1,), rewards (k,), costs (k+1,)) of the local optimal policy from ``(w, prior)``.

    ``costs`` is ``(1 - ρ) sqrt(tr Σ)`` of the believed states (running objective; zeros for
    the paper's).

    The rollout is capped at ``sol.k_bound`` (Prop. IV.1). If it is not absorbed there
    (``k < 0``), it is retried with the number of local states as cap (a path without a
    repeated state cannot be longer); a policy that still cycles is a solver error.
    """
    r = sol.rollout(int(w), int(sol.prior_index), int(sol.k_bound))
    if int(r.k) < 0:
        cap = int(np.size(sol.policy))
        logger.warning("local rollout from pose %d not absorbed within k_bound=%d; retrying "
                       "with cap %d", w, int(sol.k_bound), cap)
        r = sol.rollout(int(w), int(sol.prior_index), cap)
        if int(r.k) < 0:
            raise SolverError(f"local policy from pose {w} does not reach an absorbing state "
                              f"within {cap} steps (Prop. IV.1 violated)")
    k = int(r.k)
    if len(r.poses) < k + 1 or len(r.rewards) < k:
        raise PlannerConfigError("local_solutions.rollout", f"rollout k={k} inconsistent with "
                                 f"{len(r.poses)} poses / {len(r.rewards)} rewards")
    poses = np.asarray(r.poses[:k + 1], dtype=np.intp)
    rewards = np.asarray(r.rewards[:k], dtype=float)
    if not np.all(np.isfinite(rewards)):
        raise PlannerConfigError("local_solutions.rollout", "rollout rewards are not finite")
    if _objective(sol) == "running":
        tr = np.asarray(sol.cov_space.traces, dtype=float)[np.asarray(r.covs[:k + 1], dtype=np.intp)]
        costs = (1.0 - float(sol.rho)) * np.sqrt(np.maximum(tr, 0.0))
    else:
        costs = np.zeros(k + 1)
    return poses, rewards, costs


def _assemble(key, start_poses, rolls, visible, running=False):
    steps = np.array([r[1].size for r in rolls], dtype=np.intp)
    kmax = int(steps.max()) if steps.size else 0
    poses = np.empty((len(rolls), kmax + 1), dtype=np.intp)
    rewards = np.zeros((len(rolls), kmax))
    observed = np.zeros((len(rolls), kmax + 1), dtype=bool)
    costs = np.zeros((len(rolls), kmax + 1))
    for j, ((p, r, c), k) in enumerate(zip(rolls, steps)):
        poses[j, :k + 1] = p
        poses[j, k + 1:] = p[k]
        rewards[j, :k] = r
        costs[j, :k + 1] = c
        costs[j, k + 1:] = c[k]
        if running:                       # the absorbing self-loop keeps costing
            rewards[j, k:] = -c[k]
        observed[j, 1:k + 1] = visible[p[1:]]
    for arr in (poses, rewards, steps, start_poses, observed, costs):
        arr.setflags(write=False)
    return PhiTable(key, start_poses, poses, rewards, steps, observed, costs)


@dataclass(frozen=True)
class ClusterTrajectory:
    """Optimal trajectory ξ_{p,j} from one cluster entry point.

    Attributes
    ----------
    entry_index : int
        Index of the start in :attr:`ClusterSolution.entry_points`.
    waypoints : ndarray, shape ``(K + 1, d)``
        Robot positions (world frame, unit of the pose spaces); ``waypoints[0]`` = entry point.
    targets : ndarray of int, shape ``(K + 1,)``
        Local landmark index sensed at each waypoint (the camera aims at it), ``-1`` = none
        (the start and the switching steps, which observe nothing).
    observe : ndarray of bool, shape ``(K + 1,)``
        Whether a measurement is taken at the waypoint: every step of a local policy
        (``targets >= 0``), except poses from which the landmark is not visible when the
        local solution reports ``visible`` (see :class:`PhiTable`).
    length : float
        ``L_{p,j}``: sum of the Euclidean segment lengths.
    value : float
        Optimal cluster value ``V(all-ones, i, j, 0)`` (= discounted sum of ``rewards``).
    end_point : ndarray, shape ``(d,)``
        Last waypoint ξ(L).
    rewards : ndarray, shape ``(K,)``
        Undiscounted reward of every step (continue: eq. 3; switch: ``-ρψ``). Running
        objective: including the per-step cost of the landmarks still to be sensed and, at a
        switch, the perpetuity of the landmark left; ``value`` then also holds the discounted
        perpetuity of what remains at the end.
    order : tuple of int
        Landmarks in the order they are sensed (at least one observation); a landmark
        entered and left at ``k = 0`` (possible when its first step is not worth it) or
        never entered is not listed.
    """

    entry_index: int
    waypoints: np.ndarray
    targets: np.ndarray
    observe: np.ndarray
    length: float
    value: float
    end_point: np.ndarray
    rewards: np.ndarray = field(default_factory=lambda: np.zeros(0))
    order: tuple = ()


@dataclass(frozen=True)
class ClusterSolution:
    """Result of :func:`solve_cluster`.

    Attributes
    ----------
    landmark_ids : ndarray of int, shape ``(M,)``
        Ids of the cluster's landmarks (given, or ``0..M-1``); ``targets`` index this array.
    entry_points : ndarray, shape ``(E, d)``
        Cluster entry points ∂Z_p.
    entry_landmarks, entry_poses : ndarray of int, shape ``(E,)``
        Local landmark index and local pose index of each entry point.
    trajectories : list of ClusterTrajectory
        One per entry point, same order.
    solve_seconds : float
        Wall time of the whole solve (tables, value iteration, trajectories), s.
    n_phi_tables : int
        Φ*k tables computed in this solve (shared tables counted once).
    rho, gamma : float
        Parameters of the solve.
    """

    landmark_ids: np.ndarray
    entry_points: np.ndarray
    entry_landmarks: np.ndarray
    entry_poses: np.ndarray
    trajectories: list
    solve_seconds: float
    n_phi_tables: int
    rho: float
    gamma: float


@dataclass(frozen=True)
class ClusterModel:
    """Tables of the cluster DP (per landmark ``i`` lists; see the module docstring).

    ``entry_poses[i]`` (B_i,) switchable local entries; ``tables[i]`` the Φ*k table whose
    first B_i starts are these entries (further starts are start-only); ``positions[i]``
    (N_W_i, d) world positions; ``visited[i]`` (U_i,) poses occurring in the rollouts,
    ``slot[i]`` (S_i, K_i+1) index of ``tables[i].poses`` into ``visited[i]``;
    ``near_dist[i]`` / ``near_entry[i]`` (U_i, M) distance to / index of the nearest entry of
    every landmark ℓ (0 for ℓ = i). Running objective (module docstring): ``prior_cost``
    (M,) the per-step cost ``C_ℓ`` of a landmark still to be sensed; ``leave[i]`` (S_i, K_i+1)
    the perpetuity ``c_ik / (1 - γ)`` charged when leaving ``i`` at ``(j, k)``; both zero for
    the paper's objective.
    """

    rho: float
    gamma: float
    dim: int
    entry_poses: list
    tables: list
    positions: list
    visited: list
    slot: list
    near_dist: list
    near_entry: list
    prior_cost: np.ndarray = None
    leave: list = None
    running: bool = False

    @property
    def n_landmarks(self):
        return len(self.tables)

    def mask_cost(self, masks, i):
        """Per-step cost of the landmarks of ``masks`` other than ``i`` (``(n,)``)."""
        masks = np.asarray(masks, dtype=np.intp)
        out = np.zeros(masks.shape)
        if not self.running:
            return out
        for ell in range(self.n_landmarks):
            if ell != i:
                out = out + ((masks >> ell) & 1) * self.prior_cost[ell]
        return out

    @property
    def n_slots(self):
        """Padded number of entries per landmark in the value table."""
        return max(t.start_poses.size for t in self.tables)


def _check_params(rho, gamma):
    if isinstance(rho, bool) or not isinstance(rho, (int, float, np.floating, np.integer)) \
            or not np.isfinite(rho) or not 0.0 <= rho <= 1.0:
        raise PlannerConfigError("rho", f"must be a number in [0, 1], got {rho!r}")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.floating, np.integer)) \
            or not np.isfinite(gamma) or not 0.0 < gamma < 1.0:
        raise PlannerConfigError("gamma", f"must be a number in (0, 1), got {gamma!r}")
    return float(rho), float(gamma)


def _check_solutions(local_solutions):
    if local_solutions is None or isinstance(local_solutions, (str, bytes)):
        raise PlannerConfigError("local_solutions", "must be a non-empty list of LocalSolution")
    sols = list(local_solutions)
    if not sols:
        raise PlannerConfigError("local_solutions", "must be a non-empty list of LocalSolution")
    if len(sols) > MAX_LANDMARKS:
        raise PlannerConfigError("local_solutions", f"{len(sols)} landmarks; a cluster may have at "
                                 f"most {MAX_LANDMARKS} (the cluster DP is O(2^M))")
    dim, out = None, []
    for i, sol in enumerate(sols):
        name = f"local_solutions[{i}]"
        try:
            pos = np.asarray(sol.pose_space.positions, dtype=float)
            boundary = np.asarray(sol.pose_space.boundary)
        except AttributeError as exc:
            raise PlannerConfigError(name, f"is not a LocalSolution ({exc})") from None
        if pos.ndim != 2 or pos.shape[0] < 1 or pos.shape[1] not in (2, 3) \
                or not np.all(np.isfinite(pos)):
            raise PlannerConfigError(f"{name}.pose_space.positions",
                                     f"must be a finite (N, 2|3) array, got shape {pos.shape}")
        if dim is None:
            dim = pos.shape[1]
        elif pos.shape[1] != dim:
            raise PlannerConfigError(f"{name}.pose_space.positions", f"has dimension {pos.shape[1]}"
                                     f" but local_solutions[0] has {dim}")
        if boundary.ndim != 1 or boundary.size < 1 \
                or not np.issubdtype(boundary.dtype, np.integer) or boundary.min() < 0 or boundary.max() >= pos.shape[0]:
            raise PlannerConfigError(f"{name}.pose_space.boundary",
                                     "must be a non-empty array of pose indices")
        out.append((sol, pos, boundary.astype(np.intp)))
    return out, dim


def build_cluster_model(local_solutions, rho, gamma, extra_starts=None, cache=None):
    """Build the cluster-DP tables (Φ*k tables, nearest entry points).

    Parameters
    ----------
    local_solutions : list of LocalSolution
        One per landmark of the cluster (same spatial dimension d = 2 or 3).
    rho : float
        Travel weight ρ in [0, 1] (the switch reward is ``-ρ·distance``).
    gamma : float
        Discount γ in (0, 1).
    extra_starts : list of list of int, optional
        Per landmark, local pose indices to add as start-only entries.
    cache : PhiTableCache, optional
        Shared Φ*k cache (a fresh one is used if None).

    Returns
    -------
    ClusterModel
    """
    rho, gamma = _check_params(rho, gamma)
    checked, dim = _check_solutions(local_solutions)
    cache = PhiTableCache() if cache is None else cache
    m = len(checked)
    for sol, _, _ in checked:
        if abs(float(sol.rho) - rho) > 1e-12 or abs(float(sol.gamma) - gamma) > 1e-12:
            logger.warning("cluster rho/gamma (%g, %g) differ from a local solution's (%g, %g)",
                           rho, gamma, float(sol.rho), float(sol.gamma))
    entry_poses, tables, positions = [], [], []
    for i, (sol, pos, boundary) in enumerate(checked):
        extra = [] if extra_starts is None else [int(w) for w in extra_starts[i]
                                                 if int(w) not in set(boundary.tolist())]
        starts = np.concatenate([boundary, np.array(sorted(set(extra)), dtype=np.intp)])
        tables.append(cache.table(sol, starts))
        entry_poses.append(boundary)
        positions.append(pos)
    entry_pos = [positions[l][entry_poses[l]] for l in range(m)]
    union = np.concatenate(positions, axis=0)
    tie_tol = TIE_RTOL * (1.0 + float(np.max(np.ptp(union, axis=0))))
    visited, slot, near_dist, near_entry = [], [], [], []
    for i in range(m):
        u, inv = np.unique(tables[i].poses, return_inverse=True)
        visited.append(u)
        slot.append(inv.reshape(tables[i].poses.shape))
        p = positions[i][u]                                   # (U, d)
        dist = np.zeros((u.size, m))
        idx = np.zeros((u.size, m), dtype=np.intp)
        for l in range(m):
            if l == i:
                continue
            dd = np.linalg.norm(p[:, None, :] - entry_pos[l][None, :, :], axis=2)
            # nearest entry; near-ties (within tie_tol) go to the lowest index
            idx[:, l] = np.argmax(dd <= dd.min(axis=1, keepdims=True) + tie_tol, axis=1)
            dist[:, l] = dd[np.arange(u.size), idx[:, l]]
        near_dist.append(dist)
        near_entry.append(idx)
    objectives = {_objective(sol) for sol, _, _ in checked}
    if len(objectives) > 1:
        raise PlannerConfigError("local_solutions", f"mix objectives {sorted(objectives)}; one "
                                 f"cluster DP needs local solutions of one objective")
    running = objectives == {"running"}
    if running:
        prior_cost = np.array([(1.0 - rho) * np.sqrt(max(float(sol.cov_space.traces[sol.prior_index]), 0.0))
                               for sol, _, _ in checked])
        leave = [np.asarray(t.costs) / (1.0 - gamma) for t in tables]
    else:
        prior_cost = np.zeros(m)
        leave = [np.zeros(t.poses.shape) for t in tables]
    return ClusterModel(rho, gamma, dim, entry_poses, tables, positions, visited, slot,
                        near_dist, near_entry, prior_cost, leave, running)


class ClusterDP:
    """Exact solution of the cluster DP for a :class:`ClusterModel` (see module docstring).

    Attributes
    ----------
    model : ClusterModel
    entry_values : ndarray, shape ``(2^M, M, S_max)``
        ``V(v, i, j, 0)``; ``-inf`` where ``v_i = 0`` or ``j`` is padding.
    solve_seconds : float
        Time of the value sweep, s.
    """

    def __init__(self, model):
        self.model = model
        t0 = time.perf_counter()
        self.entry_values = self._sweep()
        self.solve_seconds = time.perf_counter() - t0

    def _switch_values(self, prev_masks, i, want_arg=True):
        """Best switch value ``S`` (n, U_i) and its landmark ``ℓ`` from each visited pose of i."""
        md = self.model
        m, n_slots = md.n_landmarks, md.n_slots
        col = np.arange(m)[None, :] * n_slots + md.near_entry[i]          # (U, M)
        flat = self.entry_values.reshape(self.entry_values.shape[0], m * n_slots)
        cand = md.gamma * flat[prev_masks[:, None, None], col[None, :, :]] \
            - md.rho * md.near_dist[i][None, :, :]                         # (n, U, M)
        if not want_arg:
            return cand.max(axis=2), None
        best = np.argmax(cand, axis=2)
        return np.take_along_axis(cand, best[..., None], axis=2)[..., 0], best

    def _backward(self, i, switch, masks):
        """Values over k for all starts of i given switch values (n, U_i) at ``masks`` (n,):
        returns (n, S, K+1)."""
        md = self.model
        tab = md.tables[i]
        s_jk = switch[:, md.slot[i]]                                        # (n, S, K+1)
        kmax = tab.rewards.shape[1]
        vals = np.empty_like(s_jk)
        if md.running:
            cost = md.mask_cost(masks, i)[:, None, None]                    # (n, 1, 1)
            s_jk = s_jk - cost - md.leave[i][None]
            stay = -cost[:, :, 0] / (1.0 - md.gamma) - md.leave[i][None, :, kmax]
            vals[:, :, kmax] = np.maximum(stay, s_jk[:, :, kmax])
            for k in range(kmax - 1, -1, -1):
                np.maximum(tab.rewards[None, :, k] - cost[:, :, 0] + md.gamma * vals[:, :, k + 1],
                           s_jk[:, :, k], out=vals[:, :, k])
            return vals
        vals[:, :, kmax] = np.maximum(0.0, s_jk[:, :, kmax])
        for k in range(kmax - 1, -1, -1):
            np.maximum(tab.rewards[None, :, k] + md.gamma * vals[:, :, k + 1], s_jk[:, :, k],
                       out=vals[:, :, k])
        return vals

    def _sweep(self):
        md = self.model
        m, n_slots = md.n_landmarks, md.n_slots
        n_masks = 1 << m
        values = np.full((n_masks, m, n_slots), -np.inf)
        self.entry_values = values
        masks = np.arange(n_masks, dtype=np.intp)
        popcount = np.zeros(n_masks, dtype=np.intp)
        for b in range(m):
            popcount += (masks >> b) & 1
        for c in range(1, m + 1):
            for i in range(m):
                sel = masks[(popcount == c) & (((masks >> i) & 1) == 1)]
                n_u, n_s = md.visited[i].size, md.tables[i].start_poses.size
                per = max(n_u * m, n_s * md.tables[i].poses.shape[1])
                step = max(1, _BLOCK // per)
                for a in range(0, sel.size, step):
                    blk = sel[a:a + step]
                    if c == 1:
                        switch = np.full((blk.size, n_u), -np.inf)
                    else:
                        switch, _ = self._switch_values(blk ^ (1 << i), i, want_arg=False)
                    values[blk, i, :n_s] = self._backward(i, switch, blk)[:, :, 0]
        return values

    def state_values(self, mask, i, j):
        """Values of the states ``(mask, i, j, k)`` for all k, and the best switch there.

        Returns
        -------
        values : ndarray, shape ``(K_i + 1,)``
            ``V(mask, i, j, k)``.
        switch : ndarray, shape ``(K_i + 1,)``
            Best switch value ``S_k`` (``-inf`` if no landmark remains).
        target : ndarray of int, shape ``(K_i + 1,)``
            Landmark ℓ of the best switch.
        """
        md = self.model
        mask, i, j = int(mask), int(i), int(j)
        if not (mask >> i) & 1:
            raise PlannerConfigError("mask", f"landmark {i} must be in the mask {mask:#x}")
        if not 0 <= j < md.tables[i].start_poses.size:
            raise PlannerConfigError("j", f"entry {j} out of range for landmark {i}")
        prev = np.array([mask ^ (1 << i)], dtype=np.intp)
        if prev[0] == 0:
            switch = np.full((1, md.visited[i].size), -np.inf)
            best = np.zeros((1, md.visited[i].size), dtype=np.intp)
        else:
            switch, best = self._switch_values(prev, i)
        sl = md.slot[i][j]
        s_k, r_k = switch[0, sl], md.tables[i].rewards[j]
        cost = float(md.mask_cost(np.array([mask]), i)[0])
        if md.running:
            s_k = s_k - cost - md.leave[i][j]
        stay = self.stay_value(mask, i, j)
        vals = np.empty_like(s_k)
        vals[-1] = max(stay, s_k[-1])
        for k in range(r_k.size - 1, -1, -1):  # same recursion as _backward, one row
            vals[k] = max(r_k[k] - cost + md.gamma * vals[k + 1], s_k[k])
        return vals, s_k, best[0, sl]

    def stay_value(self, mask, i, j):
        """Value of ending the cluster at the absorbed state of ``(mask, i, j)``: 0 for the
        paper's objective, the perpetuity of the remaining costs for the running one."""
        md = self.model
        if not md.running:
            return 0.0
        cost = float(md.mask_cost(np.array([int(mask)]), int(i))[0])
        return -cost / (1.0 - md.gamma) - float(md.leave[int(i)][int(j), -1])

    def value(self, mask, i, j, k=0):
        """``V(mask, i, j, k)`` (k is clipped to ``K_ij``, where the state is absorbing)."""
        vals, _, _ = self.state_values(mask, i, j)
        return float(vals[min(int(k), vals.size - 1)])

    def trajectory(self, i, j, mask=None, entry_index=0):
        """Follow the optimal policy from ``(mask, i, j, 0)`` (default: all landmarks to sense).

        Returns
        -------
        ClusterTrajectory
        """
        md = self.model
        m = md.n_landmarks
        mask = (1 << m) - 1 if mask is None else int(mask)
        i, j = int(i), int(j)
        tab = md.tables[i]
        points = [md.positions[i][tab.poses[j, 0]]]
        targets, observe, rewards = [-1], [False], []
        k = 0
        vals, switch, target = self.state_values(mask, i, j)
        value = float(vals[0])
        while True:
            tab = md.tables[i]
            absorbed = k >= tab.steps[j]
            cost = float(md.mask_cost(np.array([mask]), i)[0])
            if absorbed:
                go = switch[k] > self.stay_value(mask, i, j)
            else:
                go = tab.rewards[j, k] - cost + md.gamma * vals[k + 1] < switch[k]
            if not go:
                if absorbed:
                    break
                k += 1
                points.append(md.positions[i][tab.poses[j, k]])
                targets.append(i)
                observe.append(bool(tab.observed[j, k]))
                rewards.append(float(tab.rewards[j, k - 1]) - cost)
                continue
            ell = int(target[k])
            u = md.slot[i][j, k]
            j_new = int(md.near_entry[i][u, ell])
            rewards.append(-md.rho * float(md.near_dist[i][u, ell]) - cost
                           - float(md.leave[i][j, k]))
            mask ^= 1 << i
            i, j, k = ell, j_new, 0
            vals, switch, target = self.state_values(mask, i, j)
            points.append(md.positions[i][md.tables[i].poses[j, 0]])
            targets.append(-1)
            observe.append(False)
        waypoints = np.array(points, dtype=float).reshape(len(points), md.dim)
        targets = np.array(targets, dtype=np.intp)
        order = tuple(int(t) for t, _ in itertools.groupby(targets.tolist()) if t >= 0)
        length = float(np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)))
        return ClusterTrajectory(int(entry_index), waypoints, targets,
                                 np.array(observe, dtype=bool), length, value,
                                 waypoints[-1].copy(), np.array(rewards, dtype=float), order)


def _locate_entries(positions, entry_points, dim, entry_edges):
    """Map cluster entry positions to (landmark, pose) pairs (first landmark containing them)."""
    owner = np.concatenate([np.full(p.shape[0], i, dtype=np.intp) for i, p in enumerate(positions)])
    local = np.concatenate([np.arange(p.shape[0], dtype=np.intp) for p in positions])
    union = np.concatenate(positions, axis=0)
    if entry_points is None:
        idx = cluster_entry_points(union, include_edges=entry_edges)
        return union[idx], owner[idx], local[idx]
    pts = np.asarray(entry_points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != dim or pts.shape[0] < 1 or not np.all(np.isfinite(pts)):
        raise PlannerConfigError("entry_points", f"must be a finite (E, {dim}) array with E >= 1, "
                                 f"got shape {pts.shape}")
    tol = 1e-6 * max(1.0, float(np.max(np.ptp(union, axis=0))))
    found = np.empty(pts.shape[0], dtype=np.intp)
    for e, p in enumerate(pts):
        d = np.linalg.norm(union - p, axis=1)
        hit = int(np.argmin(d))  # first minimum = lowest landmark index
        if d[hit] > tol:
            raise PlannerConfigError(f"entry_points[{e}]", "is not a pose of any local pose space")
        found[e] = hit
    return union[found], owner[found], local[found]


def solve_cluster(local_solutions, rho, gamma, entry_points=None, landmark_ids=None, cache=None,
                  entry_edges=True):
    """Solve the cluster DP and extract the optimal trajectory from every cluster entry point.

    Parameters
    ----------
    local_solutions : list of LocalSolution
        One per landmark of the cluster (same dimension d = 2 or 3).
    rho : float
        Travel weight ρ in [0, 1].
    gamma : float
        Discount γ in (0, 1).
    entry_points : array_like, shape ``(E, d)``, optional
        Cluster entry points; each must coincide (within 1e-6 of the cluster extent) with a
        pose of some local space. Default: the poses of the union of the local pose spaces
        lying on the boundary of its convex hull (§V; :func:`clustering.cluster_entry_points`),
        in index order of the stacked pose spaces. A pose shared by several spaces belongs
        to the first landmark containing it.
    landmark_ids : array_like of int, shape ``(M,)``, optional
        Ids to report (default ``0..M-1``).
    cache : PhiTableCache, optional
        Share Φ*k tables with other solves.
    entry_edges : bool
        With the default entry points: also the poses lying on hull edges/facets (True,
        "lying on the boundary" of §V), or the hull vertices only (False).

    Returns
    -------
    ClusterSolution

    Raises
    ------
    PlannerConfigError
        Naming the field: ``local_solutions`` (empty, too many, not LocalSolutions,
        mismatched dimensions, bad boundary), ``rho``, ``gamma``, ``entry_points``,
        ``landmark_ids``.
    """
    t0 = time.perf_counter()
    rho, gamma = _check_params(rho, gamma)
    checked, dim = _check_solutions(local_solutions)
    m = len(checked)
    if landmark_ids is None:
        ids = np.arange(m, dtype=np.int64)
    else:
        ids = np.asarray(landmark_ids)
        if ids.shape != (m,) or not np.issubdtype(ids.dtype, np.integer):
            raise PlannerConfigError("landmark_ids", f"must be {m} integers, got {landmark_ids!r}")
        ids = ids.astype(np.int64)
    positions = [pos for _, pos, _ in checked]
    pts, owner, local = _locate_entries(positions, entry_points, dim, bool(entry_edges))
    cache = PhiTableCache() if cache is None else cache
    built_before = cache.n_built
    extra = [[int(w) for w, o in zip(local, owner) if o == i] for i in range(m)]
    model = build_cluster_model([s for s, _, _ in checked], rho, gamma, extra, cache)
    dp = ClusterDP(model)
    trajectories = []
    for e, (i, w) in enumerate(zip(owner, local)):
        j = int(np.flatnonzero(model.tables[i].start_poses == w)[0])
        trajectories.append(dp.trajectory(i, j, entry_index=e))
    elapsed = time.perf_counter() - t0
    logger.info("solve_cluster: M=%d, %d entry points, %d new Φ tables, sweep %.3f s, "
                "total %.3f s",
                m, len(trajectories), cache.n_built - built_before, dp.solve_seconds, elapsed)
    return ClusterSolution(ids, pts, owner, local, trajectories, elapsed,
                           cache.n_built - built_before, rho, gamma)
