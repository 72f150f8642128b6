"""Belief fidelity: how far the DP's projected covariance drifts from the exact KF's.

The local DP (§III) never sees the exact posterior: after every observation it keeps
``Π_C[(Σ^-1 + Q^-1)^-1]`` (eq. 2) and the *next* update starts from that projected matrix.
Along an executed observation sequence this module runs both chains side by side

* **believed** ``B_k``: the DP's covariance state after ``k`` observations
  (``next_cov`` of the solved local DP, i.e. exactly what the policy used), and
* **exact** ``Σ_k``: the Kalman filter covariance from the same prior with the same
  planning measurement covariances ``Q(x̂, p_k)`` (no projection),

and reports per step the ratios ``λmax(B_k) / λmax(Σ_k)`` and ``tr B_k / tr Σ_k``
(1 = faithful, > 1 the DP is pessimistic, < 1 optimistic).

The zero state (index 0, "estimation complete") stands for every covariance with
``λmax < τ`` (``τ`` = the space's ``zero_tolerance``, min(L) / 2), so its believed values
are the interval ``[0, τ)`` (``[0, n τ)`` for the trace). Its ratio is 1 while the exact
value is inside the interval and ``τ / λmax(Σ_k)`` (resp. ``n τ / tr Σ_k``) once the exact
value is above it: the DP believes the landmark finished although it is not.

A step whose observation is not taken (landmark not visible) changes neither chain and is
not counted.
"""
from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError
from .kalman import covariance_update

__all__ = ["FidelityTrace", "FidelitySummary", "belief_trace", "summarize", "local_fidelity",
           "trajectory_fidelity"]


@dataclass(frozen=True)
class FidelityTrace:
    """Believed and exact covariances along one landmark's observation sequence.

    Attributes
    ----------
    poses : ndarray of int, shape ``(K,)``
        Local pose index of every observation taken.
    states : ndarray of int, shape ``(K,)``
        DP covariance state after each observation.
    believed : ndarray, shape ``(K, n, n)``
        Matrix of each state (zeros for the zero state).
    exact : ndarray, shape ``(K, n, n)``
        Exact KF covariance after each observation.
    lambda_ratio, trace_ratio : ndarray, shape ``(K,)``
        See the module docstring.
    """

    poses: np.ndarray
    states: np.ndarray
    believed: np.ndarray
    exact: np.ndarray
    lambda_ratio: np.ndarray
    trace_ratio: np.ndarray


@dataclass(frozen=True)
class FidelitySummary:
    """Ratios pooled over every executed step of one or more traces.

    Attributes
    ----------
    steps : int
        Observations pooled.
    lambda_max, lambda_median, lambda_min : float
        Max / median / min of ``λmax(B) / λmax(Σ)`` (NaN without steps).
    trace_max, trace_median, trace_min : float
        The same for the trace.
    worst_factor : float
        ``max(lambda_max, 1 / lambda_min)``: the largest factor by which the believed
        ``λmax`` is off in either direction (1 = exact).
    zero_early : int
        Steps at which the DP believed the zero state while the exact ``λmax`` was still
        at or above the tolerance.
    """

    steps: int
    lambda_max: float
    lambda_median: float
    lambda_min: float
    trace_max: float
    trace_median: float
    trace_min: float
    worst_factor: float
    zero_early: int

    def as_dict(self):
        """Plain-JSON dict of the fields."""
        return {k: (int(v) if k in ("steps", "zero_early") else float(v))
                for k, v in self.__dict__.items()}


def _ratios(cs, states, believed, exact):
    lam_b = np.linalg.eigvalsh(believed)[:, -1]
    lam_e = np.linalg.eigvalsh(exact)[:, -1]
    tr_b = np.trace(believed, axis1=1, axis2=2)
    tr_e = np.trace(exact, axis1=1, axis2=2)
    tau = float(cs.zero_tolerance)
    zero = states == 0
    lam_r = np.where(zero, np.where(lam_e < tau, 1.0, tau / np.maximum(lam_e, 1e-300)),
                     lam_b / np.maximum(lam_e, 1e-300))
    tr_r = np.where(zero, np.where(tr_e < cs.n * tau, 1.0, cs.n * tau / np.maximum(tr_e, 1e-300)),
                    tr_b / np.maximum(tr_e, 1e-300))
    return lam_r, tr_r


def belief_trace(solution, poses, c0=None, sigma0=None):
    """Run the believed and the exact chain along observations from local ``poses``.

    Parameters
    ----------
    solution : LocalSolution
        Solved local DP (its ``next_cov`` is the believed chain, its ``q`` the planning
        measurement covariances).
    poses : array_like of int, shape ``(K,)``
        Local pose index of each observation, in order. Poses from which the landmark is
        not visible are skipped.
    c0 : int, optional
        Start state of the believed chain (default ``solution.prior_index``).
    sigma0 : array_like, shape ``(n, n)``, optional
        Start of the exact chain. Default: the matrix of the believed start state (for the
        prior that is ``Π_C(Σ_0)``, not ``Σ_0`` itself); pass ``Σ_0`` to start the exact
        chain from the true prior.

    Returns
    -------
    FidelityTrace
    """
    cs = solution.cov_space
    q = solution.q
    if q is None:
        raise PlannerConfigError("solution.q", "the local solution carries no measurement table")
    poses = np.asarray(poses, dtype=np.intp).reshape(-1)
    n_w = solution.pose_space.size
    if poses.size and (poses.min() < 0 or poses.max() >= n_w):
        raise PlannerConfigError("poses", f"pose indices must be in [0, {n_w})")
    c = solution.prior_index if c0 is None else int(c0)
    if sigma0 is None:
        sig = np.array(cs.matrices[c], dtype=float)
    else:
        sig = np.array(sigma0, dtype=float)
        if sig.shape != (cs.n, cs.n) or not np.all(np.isfinite(sig)):
            raise PlannerConfigError("sigma0", f"must be a finite ({cs.n}, {cs.n}) matrix")
    vis = np.ones(n_w, dtype=bool) if solution.visible is None else np.asarray(solution.visible)
    kept, states, believed, exact = [], [], [], []
    for w in poses:
        if not vis[w]:
            continue
        c = int(solution.next_cov[c, w])
        sig = covariance_update(sig, q[w])
        kept.append(int(w))
        states.append(c)
        believed.append(cs.matrices[c])
        exact.append(sig)
    n = cs.n
    states = np.array(states, dtype=np.intp)
    believed = np.array(believed, dtype=float).reshape(-1, n, n)
    exact = np.array(exact, dtype=float).reshape(-1, n, n)
    if states.size:
        lam_r, tr_r = _ratios(cs, states, believed, exact)
    else:
        lam_r = tr_r = np.zeros(0)
    return FidelityTrace(np.array(kept, dtype=np.intp), states, believed, exact, lam_r, tr_r)


def summarize(traces):
    """Pool the ratios of several :class:`FidelityTrace` into a :class:`FidelitySummary`."""
    traces = list(traces)
    lam = np.concatenate([t.lambda_ratio for t in traces]) if traces else np.zeros(0)
    tr = np.concatenate([t.trace_ratio for t in traces]) if traces else np.zeros(0)
    early = 0
    for t in traces:
        early += int(np.sum((t.states == 0) & (t.lambda_ratio < 1.0)))
    if lam.size == 0:
        nan = float("nan")
        return FidelitySummary(0, nan, nan, nan, nan, nan, nan, nan, 0)
    lo = float(lam.min())
    worst = max(float(lam.max()), 1.0 / lo if lo > 0 else float("inf"))
    return FidelitySummary(int(lam.size), float(lam.max()), float(np.median(lam)), lo,
                           float(tr.max()), float(np.median(tr)), float(tr.min()), worst, early)


def local_fidelity(solution, starts=None, sigma0=None):
    """Fidelity along the local optimal rollouts (eq. 9) from ``starts``.

    Parameters
    ----------
    solution : LocalSolution
    starts : array_like of int, optional
        Start poses (default: the pose space's boundary, the cluster-DP entry points).
    sigma0 : array_like, optional
        Exact prior (default: the prior state's matrix).

    Returns
    -------
    (FidelitySummary, list of FidelityTrace)
    """
    starts = solution.pose_space.boundary if starts is None else np.asarray(starts, dtype=np.intp)
    traces = []
    for w in np.asarray(starts).reshape(-1):
        ro = solution.rollout(int(w))
        traces.append(belief_trace(solution, ro.poses[1:], sigma0=sigma0))
    return summarize(traces), traces


def trajectory_fidelity(local_solutions, waypoints, targets, observe, priors=None):
    """Fidelity along an executed cluster trajectory (cluster DP or any other planner).

    Parameters
    ----------
    local_solutions : list of LocalSolution
        One per landmark, in the pose frame of the waypoints (translated copies).
    waypoints : array_like, shape ``(K + 1, d)``
    targets : array_like of int, shape ``(K + 1,)``
        Landmark observed at each waypoint (-1: none).
    observe : array_like of bool, shape ``(K + 1,)``
    priors : array_like, shape ``(M, n, n)``, optional
        Exact priors (default: each solution's prior state matrix).

    Returns
    -------
    (FidelitySummary, list of FidelityTrace)
        One trace per landmark (possibly empty).

    Raises
    ------
    PlannerConfigError
        A waypoint observing a landmark is not a pose of that landmark's local space.
    """
    wp = np.asarray(waypoints, dtype=float)
    tg = np.asarray(targets, dtype=np.intp).reshape(-1)
    ob = np.asarray(observe, dtype=bool).reshape(-1)
    if not (len(wp) == tg.size == ob.size):
        raise PlannerConfigError("trajectory", "waypoints, targets and observe differ in length")
    traces = []
    for i, sol in enumerate(local_solutions):
        sel = np.flatnonzero((tg == i) & ob)
        pos = np.asarray(sol.pose_space.positions, dtype=float)
        d = np.linalg.norm(pos[None, :, :] - wp[sel][:, None, :], axis=2) if sel.size else \
            np.zeros((0, len(pos)))
        poses = np.argmin(d, axis=1) if sel.size else np.zeros(0, dtype=np.intp)
        scale = 1e-6 * max(1.0, float(np.max(np.ptp(pos, axis=0))))
        if sel.size and np.max(d[np.arange(sel.size), poses]) > scale:
            raise PlannerConfigError("trajectory", f"a waypoint observing landmark {i} is not a "
                                                   f"pose of its local space")
        sigma0 = None if priors is None else np.asarray(priors, dtype=float)[i]
        traces.append(belief_trace(sol, poses, sigma0=sigma0))
    return summarize(traces), traces
