"""Local DP of §III: optimal sensing of one landmark over S = W x C.

Model
-----
* State ``(w, c)``: pose index ``w`` of the :class:`~planner_core.pose_spaces.PoseSpace`
  and covariance state ``c`` of the :class:`~planner_core.covariance_space.CovarianceSpace`.
* Action: move to any pose ``w'`` of W (``w' = w`` is "stay") and observe from there.
* Transition (eq. 2): ``w -> w'``, ``c -> next_cov[c, w'] = Pi_C((Sigma_c^-1 + Q_w'^-1)^-1)``
  (the exact successor for the exact states of a space with ``exact_depth > 0``)
  (information form in closed form; every state of C and every Q is positive definite
  and well conditioned, and it agrees with the Joseph form of
  :func:`planner_core.kalman.covariance_update` to ~1e-15). Where the landmark is
  not visible from ``w'`` (``stereo.measurement_covariance`` returns visible False) there
  is no measurement and ``next_cov[c, w'] = c``. The zero state 0 is absorbing:
  ``next_cov[0, :] = 0`` with no reward and, since staying is free, no cost.
* Reward (eq. 3): ``(1 - rho) info_reward[c, w'] - rho psi(w, w')`` with ``psi`` the
  Euclidean distance and ``info_reward[c, w'] = sqrt(max(tr(Sigma_c - Sigma_next), 0))``
  where ``Sigma_next`` is the *projected* next state: the projection can round the trace
  up, and a negative difference is clamped to 0 (no information, no negative reward).
* Objective (``LocalProblem.objective``): ``"paper"`` is eq. 3 above. ``"running"`` is
  the running-cost form of the same trade-off (not in the paper; see
  :func:`step_reward_table`): every step costs the uncertainty that remains after it,
  ``-(1 - rho) sqrt(tr Sigma_post) - rho psi(w, w')`` with the *unprojected* posterior
  ``Sigma_post = (Sigma_c^-1 + Q_w'^-1)^-1`` (so the step that completes the estimate
  still pays for what it leaves, and the best final view is preferred), and the zero
  state costs nothing afterwards.
  Eq. 3's square root of a *difference* is concave, so splitting one trace reduction over
  several observations earns more reward (``sqrt(a) + sqrt(b) > sqrt(a + b)``) and the
  optimal policy takes many small views; the running cost (the infinite-horizon,
  discounted form of the sum-of-costs objective of ε-δ RVI with ``g = sqrt(tr)``) pays
  for reaching the tolerance in few steps instead.
* Residual weight (``LocalProblem.residual_weight`` ``κ >= 0``, running objective only):
  the step that completes the estimate (enters the zero state) costs ``(1 + κ)`` times the
  uncertainty it leaves, ``-(1 + κ)(1 - rho) sqrt(tr Sigma_post)``. The zero state
  forgives every later cost, so with ``κ = 0`` a final view that leaves twice the
  uncertainty is only charged once; ``κ`` stands for the steps over which that residual
  still matters; it must stay below ``gamma / (1 - gamma)``, where completing would cost
  more than keeping the residual forever. A larger ``κ`` buys better final views with more
  travel; it never changes the number of states.
* ``LocalProblem.allow_stay = False`` removes the action "remain stationary and observe
  again" wherever that observation would change the state (§VI-A's "basic heuristic
  adjustment": under real stereo noise a repeated view repeats its bias); staying where
  nothing is gained (the zero state, a pose without a measurement) remains allowed.
* Observation timing (``LocalProblem.observe``). Eq. 2 observes at the current pose
  ``p_{k-1}`` and then moves (``"origin"``); this module's default moves first and
  observes at the destination (``"destination"``). The two are the same DP shifted by one
  step: with ``X`` the eq. 2 value, ``X(w, c) = (1 - rho) g(c, w) + gamma V'(w, next(c, w))``
  where ``V'`` is the destination-form value with travel weight ``rho / gamma`` (the
  travel of a step is paid one step before the observation it leads to), and the eq. 2
  policy is ``mu(w, c) = mu'(w, next(c, w))``. So ``"origin"`` solves the destination form
  with travel ``rho / gamma`` and its rollouts start with the forced observation at the
  start pose (for the cluster DP: at the entry point) before following ``mu'``.
* For planar planning (``n = 2``) the rig sits at ``[x, y, camera_height]``, looks at the
  landmark's 3-D prior mean, and the planar block of the 3-D ``Q`` is used.

Solver
------
The covariance part of the transition does not depend on the current pose, so with
``B(c, w') = (1 - rho) g(c, w') + gamma V(w', next(c, w'))`` the Bellman operator is
``V(w, c) = max_w' [B(c, w') - rho psi(w, w')]``, a max-plus product with the distance
matrix. :func:`solve_local` condenses the graph ``c -> next(c, w')`` into strongly
connected components (Lemma III.2 makes it acyclic up to self loops; rounding could in
principle create longer cycles) and sweeps the levels sinks-first (Gauss-Seidel). A
level without cycles is solved exactly in one pass (self loops in closed form, see
:func:`solve_local`), a level with cycles is iterated; every product uses the exact
pruned max-plus of :mod:`planner_core.maxplus`. A final synchronous Bellman application
gives the greedy policy and the sup-norm residual; the sweep is repeated until the
residual is below ``tol``. :func:`solve_local_plain` is the baseline: plain synchronous
vectorized value iteration (dense max-plus) over the same tables.

Without gaining stays (``allow_stay = False``) a pose may only be observed again after
leaving it; the acyclic levels then also consider leaving to a pose where nothing is gained
and coming back, which covers every such detour (longer ones cost more travel and discount).

Ties in the greedy policy are broken in favour of staying (otherwise a deterministic
maximizer is taken), which makes every zero-gain state a fixed point.
"""
import logging
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .covariance_space import CovarianceSpace
from .errors import PlannerConfigError, SolverError
from .maxplus import Neighbours, maxplus_dense, maxplus_pruned
from .pose_spaces import PoseSpace
from .smallsym import components, inverse_components
from .stereo import P_R1, StereoCamera, measurement_covariance, planar_block

__all__ = ["LocalProblem", "LocalSolution", "Rollout", "TransitionTables", "measurement_table",
           "transition_tables", "step_reward_table", "solve_local", "solve_local_plain",
           "bellman_residual", "check_residual_weight", "OBJECTIVES"]

logger = logging.getLogger(__name__)

#: Information terms of the local reward (see the module docstring).
OBJECTIVES = ("paper", "running")
#: When a step observes (see the module docstring).
OBSERVE = ("destination", "origin")
#: Posteriors projected per batch in :func:`transition_tables` (bounds its temporaries).
_CHUNK = 1 << 14


def _check_spd(name, a, n):
    a = np.asarray(a, dtype=float)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise PlannerConfigError(name, f"must be a finite ({n}, {n}) matrix, got shape {a.shape}")
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
        raise PlannerConfigError(name, "must be symmetric")
    try:
        np.linalg.cholesky(0.5 * (a + a.T))
    except np.linalg.LinAlgError:
        raise PlannerConfigError(name, "must be positive definite") from None
    return 0.5 * (a + a.T)


@dataclass(frozen=True, eq=False)
class LocalProblem:
    """One local DP.

    Parameters
    ----------
    pose_space : PoseSpace
    cov_space : CovarianceSpace
        Its dimension must be 2 if ``planar`` else 3.
    camera : StereoCamera
    pixel_cov : ndarray, shape ``(3, 3)``
        Pixel covariance ``P``, px^2 (default ``P_r1``).
    prior_cov : ndarray, shape ``(n, n)``
        Prior covariance ``Sigma_0``, symmetric positive definite.
    rho : float
        Trade-off of eq. 3, in [0, 1].
    gamma : float
        Discount factor, in (0, 1).
    planar : bool, optional
        Plan with the planar block of Q (n = 2). Default: ``pose_space.d == 2``.
    prior_mean : ndarray, shape ``(3,)``, optional
        3-D landmark prior mean the rig looks at. Default: ``pose_space.center`` for
        d = 3, ``[center_x, center_y, 0]`` for d = 2.
    objective : {"paper", "running"}
        Information term of the reward (module docstring). Default: eq. 3.
    allow_stay : bool
        Whether staying at the current pose and observing again is an action where it gains
        information (module docstring). Default True (the paper's action set).
    observe : {"destination", "origin"}
        Observe after the move (default) or before it, as eq. 2 (module docstring).
    residual_weight : float
        ``κ >= 0``: extra weight of the uncertainty left by the step that completes the
        estimate (module docstring). Running objective only; default 0.
    """

    pose_space: PoseSpace
    cov_space: CovarianceSpace
    camera: StereoCamera = field(default_factory=lambda: StereoCamera.from_fov(1024, 1024, 70.0))
    pixel_cov: np.ndarray = field(default_factory=lambda: P_R1.copy())
    prior_cov: np.ndarray = None
    rho: float = 0.5
    gamma: float = 0.99
    planar: bool = None
    prior_mean: np.ndarray = None
    objective: str = "paper"
    allow_stay: bool = True
    observe: str = "destination"
    residual_weight: float = 0.0

    def __post_init__(self):
        if not isinstance(self.pose_space, PoseSpace):
            raise PlannerConfigError("pose_space", "must be a PoseSpace")
        if not isinstance(self.cov_space, CovarianceSpace):
            raise PlannerConfigError("cov_space", "must be a CovarianceSpace")
        if not isinstance(self.camera, StereoCamera):
            raise PlannerConfigError("camera", "must be a StereoCamera")
        planar = self.pose_space.d == 2 if self.planar is None else bool(self.planar)
        n = 2 if planar else 3
        if self.cov_space.n != n:
            raise PlannerConfigError("cov_space.n", f"must be {n} for planar={planar}, got {self.cov_space.n}")
        object.__setattr__(self, "planar", planar)
        object.__setattr__(self, "pixel_cov", _check_spd("pixel_cov", self.pixel_cov, 3))
        if self.prior_cov is None:
            raise PlannerConfigError("prior_cov", "is required")
        object.__setattr__(self, "prior_cov", _check_spd("prior_cov", self.prior_cov, n))
        for name, lo, hi, lo_open, hi_open in (("rho", 0.0, 1.0, False, False), ("gamma", 0.0, 1.0, True, True)):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise PlannerConfigError(name, f"must be a number, got {v!r}") from None
            ok = np.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
            if not ok:
                raise PlannerConfigError(name, f"must be in {'(' if lo_open else '['}{lo}, {hi}"
                                               f"{')' if hi_open else ']'}, got {v!r}")
            object.__setattr__(self, name, v)
        if self.prior_mean is None:
            c = self.pose_space.center
            mean = c if self.pose_space.d == 3 else np.array([c[0], c[1], 0.0])
        else:
            mean = np.asarray(self.prior_mean, dtype=float)
            if mean.shape != (3,) or not np.all(np.isfinite(mean)):
                raise PlannerConfigError("prior_mean", f"must be a finite 3-vector, got {self.prior_mean!r}")
        object.__setattr__(self, "prior_mean", np.array(mean, dtype=float))
        if self.objective not in OBJECTIVES:
            raise PlannerConfigError("objective", f"must be one of {OBJECTIVES}, got {self.objective!r}")
        if not isinstance(self.allow_stay, (bool, np.bool_)):
            raise PlannerConfigError("allow_stay", f"must be a bool, got {self.allow_stay!r}")
        if self.observe not in OBSERVE:
            raise PlannerConfigError("observe", f"must be one of {OBSERVE}, got {self.observe!r}")
        object.__setattr__(self, "residual_weight",
                           check_residual_weight(self.residual_weight, self.objective,
                                                 self.gamma))

    @property
    def travel_weight(self):
        """Weight of ``psi`` in the solved Bellman equation: ``rho``, or ``rho / gamma`` for
        ``observe="origin"`` (module docstring)."""
        return self.rho / self.gamma if self.observe == "origin" else self.rho


@dataclass(frozen=True, eq=False)
class Rollout:
    """Closed-loop trajectory ``Phi^{*k}`` (eq. 9) from one start state.

    Attributes
    ----------
    poses, covs : ndarray of int, shape ``(K + 1,)``
    rewards : ndarray, shape ``(K,)``
        Eq. 3 per step, undiscounted.
    positions : ndarray, shape ``(K + 1, d)``
    length : float
        Total travel ``sum psi``.
    k : int
        Steps until the absorbing state (``covs[k]`` absorbing); equals ``K`` unless
        ``max_steps`` cut the rollout first (then ``k = -1``).
    """

    poses: np.ndarray
    covs: np.ndarray
    rewards: np.ndarray
    positions: np.ndarray
    length: float
    k: int

    def discounted_reward(self, gamma):
        """``sum_t gamma^t rewards[t]``."""
        return float(np.sum(self.rewards * gamma ** np.arange(len(self.rewards))))


@dataclass(eq=False)
class LocalSolution:
    """Solved local DP (see the module docstring for the semantics of every table).

    Attributes
    ----------
    pose_space : PoseSpace
    cov_space : CovarianceSpace
    policy : ndarray of int, shape ``(N_W, N_C)``
        Next pose index ``mu*(w, c)``.
    next_cov : ndarray of int, shape ``(N_C, N_W)``
        Covariance state after observing from pose ``w'``.
    info_reward : ndarray, shape ``(N_C, N_W)``
        ``sqrt(max(tr(Sigma_c - Sigma_next), 0))``.
    value : ndarray, shape ``(N_W, N_C)``
    prior_index : int
        ``Pi_C(Sigma_0)``.
    k_bound : int
        Prop. IV.1 bound: the largest number of steps any state needs under ``policy`` to
        reach an absorbing state (computed exactly on the closed-loop graph).
    rho, gamma : float
    iterations : int
        Sweeps (ordered solver: full-equivalent sweeps) or iterations (plain VI).
    residual : float
        Sup-norm Bellman residual ``||T V - V||`` of ``value``.
    solve_seconds : float
        Wall time of tables + value iteration + policy analysis.
    vi_seconds : float
        Wall time of the value iteration alone.
    distances : ndarray, shape ``(N_W, N_W)``
        ``psi`` between all poses.
    visible : ndarray of bool, shape ``(N_W,)``
        Whether the landmark is measured from each pose.
    q : ndarray, shape ``(N_W, n, n)``
        Planning measurement covariances (NaN where not visible).
    objective : str
        Information term the policy was solved for (``"paper"``: eq. 3).
    post_trace : ndarray, shape ``(N_C, N_W)``, optional
        Trace of the unprojected posterior of every transition (:func:`transition_tables`).
    allow_stay : bool
        The action set the policy was solved for (:class:`LocalProblem`).
    observe : str
        Observation timing (:class:`LocalProblem`); ``"origin"`` rollouts start with the
        observation at the start pose.
    residual_weight : float
        ``κ`` of the running objective the policy was solved for (:class:`LocalProblem`).
    """

    pose_space: PoseSpace
    cov_space: CovarianceSpace
    policy: np.ndarray
    next_cov: np.ndarray
    info_reward: np.ndarray
    value: np.ndarray
    prior_index: int
    k_bound: int
    rho: float
    gamma: float
    iterations: int = 0
    residual: float = float("nan")
    solve_seconds: float = float("nan")
    vi_seconds: float = float("nan")
    distances: np.ndarray = None
    visible: np.ndarray = None
    q: np.ndarray = None
    objective: str = "paper"
    post_trace: np.ndarray = None
    allow_stay: bool = True
    observe: str = "destination"
    residual_weight: float = 0.0

    def __post_init__(self):
        if self.distances is None:
            self.distances = self.pose_space.distances()
        self._w_reward = None

    @property
    def w_reward(self):
        """``(N_C, N_W)`` information part of the step reward (:func:`step_reward_table`)."""
        if self._w_reward is None:
            self._w_reward = step_reward_table(self.info_reward, self.post_trace, self.rho,
                                               self.objective, self.next_cov,
                                               self.residual_weight)
        return self._w_reward

    @property
    def n_states(self):
        """``N_W * N_C``."""
        return int(self.value.size)

    def travel(self, w, w2):
        """``psi(w, w2)``: Euclidean distance between poses ``w`` and ``w2``."""
        return float(self.distances[w, w2])

    def is_absorbing(self, w, c):
        """Whether ``(w, c)`` is a fixed point of the closed loop (stays, gains nothing)."""
        return bool(self.policy[w, c] == w and self.next_cov[c, w] == c)

    def step_reward(self, w, c, w2):
        """Reward (eq. 3, or the running form) of moving from ``(w, c)`` to ``w2`` and observing."""
        if c == 0:
            return 0.0
        return float(self.w_reward[c, w2] - self.travel_weight * self.distances[w, w2])

    @property
    def travel_weight(self):
        """Weight of ``psi`` in the solved Bellman equation (:attr:`LocalProblem.travel_weight`)."""
        return self.rho / self.gamma if self.observe == "origin" else self.rho

    def rollout(self, w0, c0=None, max_steps=None):
        """Follow the policy from ``(w0, c0)`` (default ``c0 = prior_index``), eq. 9.

        Stops at the first absorbing state, or after ``max_steps`` (default ``k_bound``).
        With ``observe="origin"`` the first step observes at ``w0`` without moving (eq. 2).

        Returns
        -------
        Rollout
        """
        c = self.prior_index if c0 is None else int(c0)
        w = int(w0)
        if not (0 <= w < self.pose_space.size and 0 <= c < self.cov_space.size):
            raise PlannerConfigError("rollout.start", f"state ({w0}, {c0}) out of range")
        cap = self.k_bound if max_steps is None else int(max_steps)
        poses, covs, rewards = [w], [c], []
        k = -1
        if self.observe == "origin" and c != 0 and cap > 0:
            rewards.append(self.step_reward(w, c, w))          # eq. 2: observe where it stands
            c = int(self.next_cov[c, w])
            poses.append(w)
            covs.append(c)
        for _ in range(cap + 1):
            if self.is_absorbing(w, c):
                k = len(rewards)
                break
            if len(rewards) == cap:
                break
            w2 = int(self.policy[w, c])
            rewards.append(self.step_reward(w, c, w2))
            c = int(self.next_cov[c, w2])
            w = w2
            poses.append(w)
            covs.append(c)
        poses = np.array(poses)
        return Rollout(poses, np.array(covs), np.array(rewards, dtype=float),
                       self.pose_space.positions[poses],
                       float(np.sum(self.distances[poses[:-1], poses[1:]])), k)


def measurement_table(problem):
    """Measurement covariance at every pose.

    Returns
    -------
    q : ndarray, shape ``(N_W, n, n)``
        ``Q(x_hat, w)`` (planar block for n = 2); NaN where not visible.
    visible : ndarray of bool, shape ``(N_W,)``
    """
    cams = problem.pose_space.camera_positions()
    q, visible = measurement_covariance(problem.camera, cams, problem.prior_mean, problem.pixel_cov)
    if problem.planar:
        q = planar_block(q)
    return q, visible


def transition_tables(problem, q=None, visible=None, with_post_trace=False):
    """Pose-independent covariance transitions.

    Returns
    -------
    next_cov : ndarray of int, shape ``(N_C, N_W)``
    info_reward : ndarray, shape ``(N_C, N_W)``
    post_trace : ndarray, shape ``(N_C, N_W)``
        Only with ``with_post_trace``: ``tr (Sigma_c^-1 + Q_w'^-1)^-1`` before the
        projection (``tr Sigma_c`` where the landmark is not visible, 0 from the zero state).
    """
    if q is None:
        q, visible = measurement_table(problem)
    cs = problem.cov_space
    n_c, n_w, n = cs.size, problem.pose_space.size, cs.n
    next_cov = np.repeat(np.arange(n_c)[:, None], n_w, axis=1)
    post_trace = np.repeat(cs.traces[:, None], n_w, axis=1) if with_post_trace else None
    vis = np.nonzero(visible)[0]
    # states sharing a matrix (alpha = 1 duplicates) share their posteriors
    uniq = np.nonzero((cs.canonical == np.arange(n_c)) & (np.arange(n_c) > 0))[0]
    if vis.size and uniq.size:
        # (Sigma^-1 + Q^-1)^-1 in closed form on component arrays (planner_core.smallsym)
        s_inv = components(np.linalg.inv(cs.matrices[uniq]))
        q_inv = components(np.linalg.inv(q[vis]))
        rows = np.empty((n_c, vis.size), dtype=np.int64)
        ptr = np.zeros((n_c, vis.size)) if with_post_trace else None
        diag = (0, 2) if n == 2 else (0, 3, 5)
        step = max(1, _CHUNK // vis.size)          # bounded temporaries for large spaces
        for lo in range(0, uniq.size, step):
            part = slice(lo, lo + step)
            info = tuple((a[part, None] + b[None, :]).reshape(-1) for a, b in zip(s_inv, q_inv))
            post = inverse_components(info)
            proj = cs.project_components(post).reshape(-1, vis.size)
            if cs.config.rounding == "cover":      # the current state covers the posterior too
                here = uniq[part][:, None]
                proj = np.where(cs.traces[proj] < cs.traces[here] * (1.0 - 1e-12), proj, here)
            rows[uniq[part]] = proj
            if with_post_trace:
                ptr[uniq[part]] = sum(post[d] for d in diag).reshape(-1, vis.size)
        dup = np.nonzero(cs.canonical != np.arange(n_c))[0]
        rows[dup] = rows[cs.canonical[dup]]
        if with_post_trace:
            ptr[dup] = ptr[cs.canonical[dup]]
            post_trace[1:, vis] = ptr[1:]
        if cs.n_grid < n_c:                        # exact states: exact successors
            ex = cs.exact_next[:, vis]
            rows[cs.n_grid:] = np.where(ex >= 0, ex, rows[cs.n_grid:])
        next_cov[1:, vis] = rows[1:]
    next_cov[0, :] = 0
    diff = cs.traces[:, None] - cs.traces[next_cov]
    info = np.sqrt(np.maximum(diff, 0.0))
    if with_post_trace:
        post_trace[0, :] = 0.0
        return next_cov, info, post_trace
    return next_cov, info


def check_residual_weight(value, objective, gamma=None):
    """Validated residual weight ``κ`` (float).

    :class:`PlannerConfigError` if it is not a finite number >= 0, if it is non-zero for an
    objective other than ``"running"``, or (with ``gamma``) if ``κ >= γ / (1 - γ)``: from
    there on completing the estimate costs more than keeping the residual forever
    (``sqrt(tr) / (1 - γ)``), so the zero state would no longer be a goal.
    """
    if isinstance(value, (bool, np.bool_)):
        raise PlannerConfigError("residual_weight", f"must be a number >= 0, got {value!r}")
    try:
        k = float(value)
    except (TypeError, ValueError):
        raise PlannerConfigError("residual_weight", f"must be a number >= 0, got {value!r}") from None
    if not (np.isfinite(k) and k >= 0.0):
        raise PlannerConfigError("residual_weight", f"must be a finite number >= 0, got {value!r}")
    if k != 0.0 and objective != "running":
        raise PlannerConfigError("residual_weight", f"applies to the running objective only "
                                                    f"(objective is {objective!r})")
    if gamma is not None and k >= gamma / (1.0 - gamma):
        raise PlannerConfigError("residual_weight", f"must be below gamma / (1 - gamma) = "
                                                    f"{gamma / (1.0 - gamma):.6g}, got {k:g}: "
                                                    f"completing would cost more than never "
                                                    f"completing")
    return k


def step_reward_table(info_reward, post_trace, rho, objective="paper", next_cov=None,
                      residual_weight=0.0):
    """Information part of the step reward for every ``(c, w')``, shape ``(N_C, N_W)``.

    ``"paper"`` (eq. 3): ``(1 - rho) info_reward[c, w']``. ``"running"``: ``-(1 - rho)
    sqrt(post_trace[c, w'])``, the unprojected posterior (0 from the zero state), times
    ``1 + residual_weight`` where ``next_cov[c, w'] == 0`` (the step completes the
    estimate; ``next_cov`` ``(N_C, N_W)`` is required when ``residual_weight > 0``).
    The travel term ``-rho psi(w, w')`` is added by the solver.
    """
    kappa = check_residual_weight(residual_weight, objective)
    if objective == "paper":
        return (1.0 - rho) * np.asarray(info_reward, dtype=float)
    if objective == "running":
        if post_trace is None:
            raise PlannerConfigError("post_trace", "the running objective needs the posterior "
                                                   "traces (TransitionTables.post_trace)")
        out = -(1.0 - rho) * np.sqrt(np.maximum(np.asarray(post_trace, dtype=float), 0.0))
        if kappa:
            nxt = None if next_cov is None else np.asarray(next_cov)
            if nxt is None or nxt.shape != out.shape:
                raise PlannerConfigError("next_cov", f"a residual weight needs the {out.shape} "
                                                     f"transition table")
            out = np.where(nxt == 0, (1.0 + kappa) * out, out)
        out[0, :] = 0.0
        return out
    raise PlannerConfigError("objective", f"must be one of {OBJECTIVES}, got {objective!r}")


def _flat_next(next_cov):
    """Flat indices ``w' N_C + next(c, w')`` into a C-ordered ``(N_W, N_C)`` value array."""
    n_c, n_w = next_cov.shape
    return np.arange(n_w)[None, :] * n_c + next_cov


def _backup(value, cols, flat_next, w_reward, gamma):
    """``B[i, w'] = (1-rho) g[c_i, w'] + gamma V[w', next(c_i, w')]`` for c_i in cols."""
    return w_reward[cols] + gamma * np.take(value, flat_next[cols])


def _drop_gaining_stays(out, arg, b, dist, rho, gains):
    """Replace ``w' = w`` maxima where staying gains information by the best ``w' != w``.

    ``out, arg`` (N_W, m) from :func:`maxplus_pruned` of ``b`` (m, N_W); ``gains`` (m, N_W)
    says whether observing again from ``w`` changes the state of row ``i``. In place.
    """
    n_w = dist.shape[0]
    bad_w, bad_i = np.nonzero((arg == np.arange(n_w)[:, None]) & gains.T)
    step = max(1, _CHUNK // max(n_w, 1))
    for lo in range(0, bad_w.size, step):
        w, i = bad_w[lo:lo + step], bad_i[lo:lo + step]
        vals = b[i] - rho * dist[w]
        vals[np.arange(w.size), w] = -np.inf
        k = np.argmax(vals, axis=1)
        out[w, i] = vals[np.arange(w.size), k]
        arg[w, i] = k
    return out, arg


def _maxplus(b, nbrs, rho, gains=None):
    """:func:`maxplus_pruned`, without the gaining stays when ``gains`` is given."""
    out, arg = maxplus_pruned(b, nbrs, rho)
    if gains is not None:
        _drop_gaining_stays(out, arg, b, nbrs.dist, rho, gains)
    return out, arg


def _greedy(value, next_cov, w_reward, nbrs, rho, gamma, allow_stay=True):
    """One synchronous Bellman application ``T V`` with its greedy (stay-preferring) policy."""
    n_w, n_c = value.shape
    b = _backup(value, np.arange(n_c), _flat_next(next_cov), w_reward, gamma)
    gains = None if allow_stay else next_cov != np.arange(n_c)[:, None]
    new, arg = _maxplus(b, nbrs, rho, gains)
    stay = b.T                                   # moving to w' = w costs nothing
    scale = max(1.0, float(np.abs(new).max()))
    prefer = stay >= new - 1e-12 * scale
    if gains is not None:
        prefer &= ~gains.T
    policy = np.where(prefer, np.arange(n_w)[:, None], arg)
    return new, policy


def bellman_residual(solution):
    """Sup-norm Bellman residual ``||T V - V||`` of a solution, recomputed from its tables."""
    w_reward = solution.w_reward
    new, _ = _greedy(solution.value, solution.next_cov, w_reward, Neighbours(solution.distances),
                     solution.travel_weight, solution.gamma, solution.allow_stay)
    return float(np.max(np.abs(new - solution.value)))


def _component_levels(next_cov):
    """Strongly connected components of ``c -> next(c, .)`` grouped sinks-first.

    Returns
    -------
    list of (cols ndarray, cyclic bool)
        Covariance states of each level (a level depends only on earlier levels and on
        itself) and whether the level holds a component with more than one state (a
        cycle other than self loops, which need iteration).
    """
    n_c, n_w = next_cov.shape
    if n_c <= 4096:                                              # unique edges
        adj = np.zeros((n_c, n_c), dtype=bool)
        adj[np.arange(n_c)[:, None], next_cov] = True
        src, dst = np.nonzero(adj)
    else:
        key = np.unique(np.arange(n_c)[:, None] * n_c + next_cov)
        src, dst = key // n_c, key % n_c
    graph = csr_matrix((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(n_c, n_c))
    n_comp, labels = connected_components(graph, directed=True, connection="strong")
    ls, ld = labels[src], labels[dst]
    cross = ls != ld
    succ = csr_matrix((np.ones(int(cross.sum()), dtype=np.int8), (ls[cross], ld[cross])),
                      shape=(n_comp, n_comp))
    succ.sum_duplicates()
    succ.data[:] = 1     # several edges between two components: still one step of the path
    # level = length of the longest path to a sink of the (acyclic) condensation
    level = np.zeros(n_comp, dtype=np.int64)
    for _ in range(n_comp + 1):
        best = succ.multiply(level[None, :] + 1).max(axis=1).toarray().ravel().astype(np.int64)
        if np.array_equal(best, level):
            break
        level = best
    state_level = level[labels]
    comp_size = np.bincount(labels, minlength=n_comp)
    out = []
    for lv in range(int(level.max()) + 1):
        cols = np.nonzero(state_level == lv)[0]
        if cols.size:
            out.append((cols, bool(np.any(comp_size[labels[cols]] > 1))))
    return out


def _closed_loop_k(policy, next_cov, max_steps):
    """Exact Prop. IV.1 bound: max over all states of the steps to an absorbing state.

    The closed loop ``F(w, c) = (mu(w, c), next(c, mu(w, c)))`` is iterated on every
    state at once; a state is absorbing when ``F`` leaves it unchanged.

    Raises
    ------
    SolverError
        If some state does not reach an absorbing state (the closed loop has a cycle).
    """
    n_w, n_c = policy.shape
    succ = (policy * n_c + next_cov[np.arange(n_c)[None, :], policy]).reshape(-1)
    fixed = succ == np.arange(succ.size)
    cur = np.arange(succ.size)
    steps = np.zeros(succ.size, dtype=np.int64)
    active = ~fixed
    k = 0
    while active.any():
        if k >= max_steps:
            raise SolverError(f"closed-loop policy has a cycle: {int(active.sum())} states do not "
                              f"reach an absorbing state within {max_steps} steps")
        cur = succ[cur]
        steps += active
        active &= ~fixed[cur]
        k += 1
    return int(steps.max()) if steps.size else 0


@dataclass(frozen=True, eq=False)
class TransitionTables:
    """Pose-independent tables of one local DP (they do not depend on rho or gamma).

    Attributes
    ----------
    next_cov : ndarray of int, shape ``(N_C, N_W)``
    info_reward : ndarray, shape ``(N_C, N_W)``
    distances : ndarray, shape ``(N_W, N_W)``
    q : ndarray, shape ``(N_W, n, n)``
        Measurement covariances (NaN where not visible).
    visible : ndarray of bool, shape ``(N_W,)``
    seconds : float
        Time to build them.
    post_trace : ndarray, shape ``(N_C, N_W)``, optional
        Unprojected posterior traces (needed by the running objective).
    """

    next_cov: np.ndarray
    info_reward: np.ndarray
    distances: np.ndarray
    q: np.ndarray
    visible: np.ndarray
    seconds: float
    post_trace: np.ndarray = None

    @classmethod
    def build(cls, problem):
        """Measurement table, transitions and distance matrix of ``problem``."""
        t0 = time.perf_counter()
        q, visible = measurement_table(problem)
        next_cov, info, post_trace = transition_tables(problem, q, visible, with_post_trace=True)
        dist = problem.pose_space.distances()
        return cls(next_cov, info, dist, q, visible, time.perf_counter() - t0, post_trace)


def _tables(problem, tables):
    if tables is None:
        return TransitionTables.build(problem)
    n_c, n_w = problem.cov_space.size, problem.pose_space.size
    if tables.next_cov.shape != (n_c, n_w) or tables.distances.shape != (n_w, n_w):
        raise PlannerConfigError("tables", "do not match the problem's pose and covariance spaces")
    return tables


def _finish(problem, tables, value, policy, iterations, residual, t0, t_vi):
    n_w, n_c = value.shape
    k_bound = _closed_loop_k(policy, tables.next_cov, max_steps=n_w * n_c)
    k_bound += problem.observe == "origin"            # the forced first observation
    prior_index = problem.cov_space.project(problem.prior_cov)
    sol = LocalSolution(problem.pose_space, problem.cov_space, policy, tables.next_cov,
                        tables.info_reward, value, prior_index, k_bound, problem.rho, problem.gamma,
                        iterations, residual, time.perf_counter() - t0, t_vi, tables.distances,
                        np.asarray(tables.visible, dtype=bool), tables.q, problem.objective,
                        tables.post_trace, problem.allow_stay, problem.observe,
                        problem.residual_weight)
    logger.info("local DP: %d states, %d iterations, residual %.3g, K = %d, %.3f s",
                sol.n_states, iterations, residual, k_bound, sol.solve_seconds)
    return sol


def _check_tol(tol):
    try:
        ok = bool(np.isfinite(tol) and tol > 0)
    except TypeError:
        ok = False
    if not ok:
        raise PlannerConfigError("tol", f"must be positive and finite, got {tol!r}")


def solve_local(problem, tol=1e-9, progress=None, tables=None, max_sweeps=100):
    """Solve the local DP to sup-norm Bellman residual ``< tol`` (ordered Gauss-Seidel).

    The covariance states are swept level by level, sinks first, over the condensation
    of the transition graph (:func:`_component_levels`). For a level without cycles
    (only self loops, Lemma III.2) the update is exact in one pass: with ``U(w) = max
    over non-self-loop w'`` of ``B(c, w') - rho psi(w, w')``, ``V(w, c) = max(U(w), 0 if
    next(c, w) = c)``: a detour through poses that gain nothing is never better than
    going straight (triangle inequality, ``B >= 0``, ``gamma < 1``), and staying forever
    where nothing is gained is worth 0. Levels with cycles are iterated until their
    update is below ``tol (1 - gamma)``. Every max-plus product is the exact pruned
    product :func:`planner_core.maxplus.maxplus_pruned`. A final synchronous Bellman application gives the
    greedy policy and the residual; if it is not below ``tol`` the sweep is repeated.

    Parameters
    ----------
    problem : LocalProblem
    tol : float
        Target ``||T V - V||_inf`` (> 0).
    progress : callable, optional
        ``progress(done, total)`` after every level.
    tables : TransitionTables, optional
        Reuse tables built for the same pose and covariance spaces (e.g. in a rho sweep).
    max_sweeps : int

    Returns
    -------
    LocalSolution
        ``iterations`` = ordered sweeps, ``residual`` = final ``||T V - V||_inf``,
        ``vi_seconds`` = time without the tables.
    """
    _check_tol(tol)
    t0 = time.perf_counter()
    tables = _tables(problem, tables)
    t1 = time.perf_counter()
    next_cov, dist, gamma = tables.next_cov, tables.distances, problem.gamma
    w_reward = step_reward_table(tables.info_reward, tables.post_trace, problem.rho,
                                 problem.objective, tables.next_cov, problem.residual_weight)
    rho = problem.travel_weight                      # the weight of psi (module docstring)
    paper = problem.objective == "paper"
    n_w, n_c = problem.pose_space.size, problem.cov_space.size
    value = np.zeros((n_w, n_c))
    nbrs = Neighbours(dist)
    flat_next = _flat_next(next_cov)
    levels = _component_levels(next_cov)
    self_loop = next_cov == np.arange(n_c)[:, None]            # (N_C, N_W)
    no_stay = not problem.allow_stay
    for sweep in range(1, max_sweeps + 1):
        for i, (cols, cyclic) in enumerate(levels):
            if cyclic:
                for _ in range(100000):
                    b = _backup(value, cols, flat_next, w_reward, gamma)
                    new, _ = _maxplus(b, nbrs, rho, ~self_loop[cols] if no_stay else None)
                    delta = float(np.max(np.abs(new - value[:, cols])))
                    value[:, cols] = new
                    if delta < tol * (1.0 - gamma):
                        break
            else:
                b = _backup(value, cols, flat_next, w_reward, gamma)
                loops = self_loop[cols]
                b[loops] = -np.inf
                if paper:                    # staying where nothing is gained is worth 0
                    stay_zero = np.where(loops.T, 0.0, -np.inf)
                else:                        # r_c / (1 - gamma) at any loop pose, plus travel
                    stay = np.where(loops, w_reward[cols] / (1.0 - gamma), -np.inf)
                    has = loops.any(axis=1)
                    stay_zero = np.full((n_w, cols.size), -np.inf)
                    if has.any():
                        stay_zero[:, has], _ = maxplus_pruned(stay[has], nbrs, rho)
                part = ~loops.all(axis=1)    # rows where some pose gains information
                new = stay_zero
                if part.any():
                    u, _ = _maxplus(b[part], nbrs, rho, ~loops[part] if no_stay else None)
                    new[:, part] = np.maximum(u, stay_zero[:, part])
                if no_stay:                  # leave to a loop pose and come back later
                    has = loops.any(axis=1) & part
                    if has.any():
                        bl = np.where(loops[has], w_reward[cols[has]] + gamma * new[:, has].T,
                                      -np.inf)
                        det, _ = maxplus_pruned(bl, nbrs, rho)
                        new[:, has] = np.maximum(new[:, has], det)
                value[:, cols] = new
            if progress is not None:
                progress(i + 1, len(levels))
        new, policy = _greedy(value, next_cov, w_reward, nbrs, rho, gamma, problem.allow_stay)
        residual = float(np.max(np.abs(new - value)))
        if residual < tol:
            break
        value = new
    else:
        raise SolverError(f"ordered value iteration did not reach tol {tol} in {max_sweeps} sweeps "
                          f"(residual {residual:.3g})")
    return _finish(problem, tables, value, policy, sweep, residual, t0, time.perf_counter() - t1)


def solve_local_plain(problem, tol=1e-9, tables=None, max_iterations=100000):
    """Baseline: plain synchronous vectorized value iteration over the same tables.

    ``V_{k+1} = T V_k`` from ``V_0 = 0`` (dense max-plus over all ``w'``) until
    ``||T V_k - V_k||_inf < tol``; returns ``V_k`` and its greedy policy.
    """
    _check_tol(tol)
    t0 = time.perf_counter()
    tables = _tables(problem, tables)
    t1 = time.perf_counter()
    next_cov, dist, gamma = tables.next_cov, tables.distances, problem.gamma
    w_reward = step_reward_table(tables.info_reward, tables.post_trace, problem.rho,
                                 problem.objective, tables.next_cov, problem.residual_weight)
    rho = problem.travel_weight
    neg_d = -rho * dist
    n_w, n_c = problem.pose_space.size, problem.cov_space.size
    value = np.zeros((n_w, n_c))
    cols = np.arange(n_c)
    flat_next = _flat_next(next_cov)
    loop_t = (next_cov == np.arange(n_c)[:, None]).T
    if not problem.allow_stay:
        neg_d = neg_d.copy()
        np.fill_diagonal(neg_d, -np.inf)
    for it in range(1, max_iterations + 1):
        b = _backup(value, cols, flat_next, w_reward, gamma)
        new = maxplus_dense(b, neg_d)
        if not problem.allow_stay:              # staying is allowed where it gains nothing
            new = np.maximum(new, np.where(loop_t, b.T, -np.inf))
        residual = float(np.max(np.abs(new - value)))
        if residual < tol:
            break
        value = new
    else:
        raise SolverError(f"plain value iteration did not reach tol {tol} in {max_iterations} iterations")
    t_vi = time.perf_counter() - t1
    _, policy = _greedy(value, next_cov, w_reward, Neighbours(dist), rho, gamma, problem.allow_stay)
    return _finish(problem, tables, value, policy, it, residual, t0, t_vi)
