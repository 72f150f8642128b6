"""The §VI-B ε-δ RVI mission: nearest landmark, receding horizon, threshold switching.

The robot senses the landmark nearest to it (distance to the prior mean, ties: lowest index)
with receding-horizon plans of :func:`planner_core.rvi.rvi_search`: plan ``T`` steps,
execute them (or the first ``execute_steps``), replan from where it stands. As soon as the
selected landmark's covariance has ``λ_max < threshold`` (the cluster DP's tolerance: the
zero-state threshold ``min(L)/2`` of the covariance space) the rest of the plan is dropped
and the nearest unfinished landmark is selected ("if the robot following ε-δ RVI finishes
observing a landmark to the threshold, it greedily selects a new landmark", §VI-B). A
landmark whose covariance does not change during a whole plan (never visible) is given up.

Candidate poses of a plan (``candidates``): ``"all"`` poses of the problem, or
``"selected"``: the poses of the selected landmark's own local space (the local DP's action
set; the first step of a plan may still travel there from anywhere).

Budgets: ``time_budget`` (s, total planning time) and the search's ``memory_budget``
(bytes); a mission that passes either raises :class:`~planner_core.errors.SolverError`
naming the budget, the plan and the step.
"""
import logging
from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError, SolverError
from .rvi import RviProblem, rvi_search

__all__ = ["RviPlanRecord", "RviMission", "rvi_plan", "CANDIDATES"]

logger = logging.getLogger(__name__)

#: Candidate-pose rules of a plan (see the module docstring).
CANDIDATES = ("all", "selected")


@dataclass(frozen=True)
class RviPlanRecord:
    """One plan of a mission: selected ``landmark``, ``start_pose``, executed ``steps``,
    its :class:`RviSearchResult` figures (``seconds``, ``peak_bytes``, ``n_nodes``,
    ``n_expanded``) and whether the landmark reached the threshold in this plan."""

    landmark: int
    start_pose: int
    steps: int
    seconds: float
    peak_bytes: int
    n_nodes: int
    n_expanded: int
    finished: bool


@dataclass(frozen=True)
class RviMission:
    """An ε-δ RVI mission over all landmarks (§VI-B switching rule).

    Attributes
    ----------
    poses : ndarray of int, shape ``(K + 1,)``
        Visited candidate poses (``poses[0]`` = start).
    waypoints : ndarray, shape ``(K + 1, d)``
    targets : ndarray of int, shape ``(K + 1,)``
        Landmark observed at each waypoint (-1 at the start).
    observe : ndarray of bool, shape ``(K + 1,)``
        Whether a measurement is taken there (the target is visible).
    covs : ndarray, shape ``(M, n, n)``
        Final planning covariances.
    finished : ndarray of bool, shape ``(M,)``
        ``λ_max < threshold`` reached.
    plans : tuple of RviPlanRecord
    length : float
        Travelled distance.
    """

    poses: np.ndarray
    waypoints: np.ndarray
    targets: np.ndarray
    observe: np.ndarray
    covs: np.ndarray
    finished: np.ndarray
    plans: tuple
    length: float

    @property
    def planning_seconds(self):
        """Total planning time of all plans, s."""
        return float(sum(p.seconds for p in self.plans))

    @property
    def peak_bytes(self):
        """Largest tracemalloc peak of one plan, bytes."""
        return int(max((p.peak_bytes for p in self.plans), default=0))

    @property
    def n_observations(self):
        return int(np.sum(self.observe))


def rvi_plan(problem, start_pose, horizon, epsilon=0.0, delta=0.0, execute_steps=None,
             max_steps=2000, progress=None, candidates="all", time_budget=None, **search_kwargs):
    """Run the §VI-B ε-δ RVI mission: nearest landmark, receding horizon, threshold switching.

    Parameters
    ----------
    problem : RviProblem
    start_pose : int
    horizon : int
        Planning horizon T of every plan.
    epsilon, delta : float
        Pruning parameters of :func:`rvi_search`.
    execute_steps : int, optional
        Steps executed per plan before replanning (default: the whole plan, T).
    max_steps : int
        Give up (log a warning, landmarks stay unfinished) after this many steps.
    progress : callable, optional
        ``progress(n_finished, M)`` after every plan.
    candidates : {"all", "selected"}
        Candidate poses of every plan (module docstring).
    time_budget : float, optional
        Seconds of total planning time; SolverError once a plan ends past it.
    **search_kwargs
        Passed to :func:`rvi_search` (``lmi_tol``, ``max_children``, ``measure_memory``,
        ``memory_budget``).

    Returns
    -------
    RviMission
    """
    if not isinstance(problem, RviProblem):
        raise PlannerConfigError("problem", "must be an RviProblem")
    if candidates not in CANDIDATES:
        raise PlannerConfigError("candidates", f"must be one of {CANDIDATES}, got {candidates!r}")
    if time_budget is not None and not (np.isfinite(time_budget) and time_budget > 0):
        raise PlannerConfigError("time_budget", f"must be a positive number of seconds, got "
                                                f"{time_budget!r}")
    if isinstance(start_pose, bool) or not isinstance(start_pose, (int, np.integer)) \
            or not 0 <= start_pose < getattr(problem, "n_poses", 0):
        raise PlannerConfigError("start_pose", f"must be a pose index, got {start_pose!r}")
    ex = horizon if execute_steps is None else execute_steps
    if isinstance(ex, bool) or not isinstance(ex, (int, np.integer)) or ex < 1:
        raise PlannerConfigError("execute_steps", f"must be an integer >= 1, got {execute_steps!r}")
    m = problem.n_landmarks
    covs = np.array(problem.prior_covs)
    done = np.linalg.eigvalsh(covs)[:, -1] < problem.threshold
    given_up = np.zeros(m, dtype=bool)
    poses, targets, observe, plans = [int(start_pose)], [-1], [False], []
    here = int(start_pose)
    while not np.all(done | given_up) and len(poses) <= max_steps:
        open_ = np.flatnonzero(~(done | given_up))
        d = np.linalg.norm(problem.landmarks[open_] - problem.positions[here], axis=1)
        ell = int(open_[np.argmin(d)])
        cand = None
        if candidates == "selected":
            cand = np.flatnonzero(problem.owners == ell)
            if cand.size == 0:
                raise PlannerConfigError("candidates", f"landmark {ell} owns no pose "
                                         f"(RviProblem.owners); use candidates='all'")
        try:
            res = rvi_search(problem, ell, here, horizon, epsilon, delta, start_cov=covs[ell],
                             candidates=cand, **search_kwargs)
        except SolverError as exc:
            raise SolverError(f"RVI T={horizon}, plan {len(plans) + 1} (landmark {ell}): {exc}") \
                from exc
        steps, changed = 0, False
        for t in range(1, min(ex, horizon) + 1):
            here = int(res.poses[t])
            changed |= not np.array_equal(res.covs[t], covs[ell])
            covs[ell] = res.covs[t]
            poses.append(here)
            targets.append(ell)
            observe.append(bool(problem.visible[ell, here]))
            steps += 1
            if np.linalg.eigvalsh(covs[ell])[-1] < problem.threshold:
                done[ell] = True
                break
        if not changed and not done[ell]:
            logger.warning("RVI: landmark %d gained nothing in a whole plan; giving it up", ell)
            given_up[ell] = True
        plans.append(RviPlanRecord(ell, int(res.poses[0]), steps, res.seconds, res.peak_bytes,
                                   res.n_nodes, res.n_expanded, bool(done[ell])))
        if progress is not None:
            progress(int(done.sum()), m)
        spent = sum(p.seconds for p in plans)
        if time_budget is not None and spent > time_budget:
            raise SolverError(f"RVI T={horizon}: planning time {spent:.1f} s after {len(plans)} "
                              f"plan(s) passed the time budget of {time_budget:.0f} s")
    if not np.all(done):
        logger.warning("RVI mission ended with %d unfinished landmark(s)", int((~done).sum()))
    poses = np.array(poses, dtype=np.intp)
    wp = problem.positions[poses]
    return RviMission(poses, wp, np.array(targets, dtype=np.intp), np.array(observe, dtype=bool),
                      covs, done, tuple(plans),
                      float(np.sum(np.linalg.norm(np.diff(wp, axis=0), axis=1))))
