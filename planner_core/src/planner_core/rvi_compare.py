"""§VI-B comparison: cluster DP vs ε-δ RVI on one cluster (the Queens of France, Fig. 6).

Pipeline (:func:`compare_rvi`)
------------------------------
1. **Cluster DP** (ours): one local DP per distinct local problem of the scenario (landmark
   at the origin, then translated, as :mod:`planner_core.bundle_build` does), then
   :func:`planner_core.cluster_dp.solve_cluster` over all landmarks (one cluster) with the
   scenario's ``ρ, γ`` (``vi-b-queens``: ``γ = 0.999`` and the paper's "gain 0.999", i.e.
   ``ρ = 0.001`` in eq. 3). Its planning time and tracemalloc peak cover the local DPs and
   the cluster DP (which yields the optimal trajectory from *every* entry point).
2. The **start** is the cluster entry point nearest to the scenario's first robot start
   (or entry 0); both methods start there.
3. **ε-δ RVI** (:mod:`planner_core.rvi`, :mod:`planner_core.rvi_mission`) from the same
   start pose for every horizon; a landmark is observed only from poses at the ranges of
   its own local space (``range_band="local"``, the stand-off the local DPs use; otherwise
   RVI would observe from neighbouring statues' shells a few metres away); the threshold
   is the covariance space's zero-state tolerance ``min(L) / 2`` on ``λ_max`` (the cluster
   DP's tolerance, so both methods stop at the same completion threshold); each plan of
   horizon ``T`` is executed fully before replanning (until the threshold is crossed).
   Two regimes (:data:`REGIMES`; every value can be overridden):

   * ``"paper"`` (default): the regime in which the paper's RVI ran out of memory
     beyond T = 12 — a finite δ (``delta_spacing`` = 1.5 × the median nearest-neighbour
     distance between the candidate poses, so only nodes at neighbouring poses are
     compared), a travel weight, and the trade-off of the DP: cost
     ``Σ_t sqrt(tr Σ_t) + λ ψ_t`` (``cost="rms"``, the unit of eq. 1a) with
     ``λ = ρ / (1 - ρ)`` (the DP's exchange rate between metres of travel and metres of
     uncertainty), candidate poses of a plan = the selected landmark's local space (the
     local DP's action set), ε = 1e-4 length².
   * ``"info"``: the earlier configuration — information-only trace cost ``Σ_t tr Σ_t``,
     ``λ = 0``, δ = ∞, all poses as candidates. With ``λ = 0`` the future cost does not
     depend on the pose and δ = ∞ loses nothing, but the plan is the same for every
     horizon (greedy in effect).

   A horizon whose mission passes ``time_budget`` (s) or whose search passes
   ``memory_budget`` (bytes) ends the sweep; the reason is kept in ``Comparison.stopped``.
4. **Monte Carlo** (Fig. 6 bottom): ``runs`` KF runs along every trajectory
   (:func:`planner_core.stereo_sim.filter_errors`). Truth ``x_i ~ N(x̂_i, Σ_i,0)``; each
   observation projects the truth into the stereo pair (rig at the waypoint, pointed at
   the prior mean), adds pixel noise ``N(0, P)`` and triangulates with eq. 19
   (``noise="pixel"``, default; a measurement whose noisy pixels leave the image is
   dropped), also rounds the pixels to the grid first (``"quantized"``), or samples
   ``x + N(0, Q)`` (``"gaussian"``). The filter fuses it with the planning ``Q(x̂_0, p)``.
   The error after ``k`` observations is ``Σ_i |x̂_i - x_i|``.
"""
import dataclasses
import logging
import time
import tracemalloc

import numpy as np

from .bundle_build import LocalSpec, local_key, local_problem
from .cluster_dp import MAX_LANDMARKS, build_cluster_model, solve_cluster
from .belief_fidelity import trajectory_fidelity
from .errors import PlannerConfigError, SolverError
from .kalman import covariance_update
from .local_dp import solve_local
from .rvi import build_rvi_problem
from .rvi_mission import rvi_plan
from .scenario import Scenario, load_scenario
from .stereo import measurement_covariance
from .stereo_sim import filter_errors

__all__ = ["MethodRun", "Comparison", "prepare", "run_cluster_dp", "run_rvi", "monte_carlo_errors",
           "compare_rvi", "comparison_dict", "rvi_problem", "regime_settings", "REGIMES",
           "DEFAULT_EPSILON", "DEFAULT_DELTA", "DEFAULT_TRAVEL_WEIGHT", "PAPER_FIG6"]

logger = logging.getLogger(__name__)

#: ε (length²) and δ (length) of the comparison: ε well below the threshold λ_max < min(L)/2
#: (2.8e-4 m² for vi-b-queens), δ = ∞ (every retained node is compared).
DEFAULT_EPSILON = 1e-4
DEFAULT_DELTA = float("inf")
#: RVI travel weight λ (cost per length unit): information-only cost, as in [2].
DEFAULT_TRAVEL_WEIGHT = 0.0
#: RVI settings of the two regimes (module docstring). ``travel_weight`` "rho" means
#: ρ / (1 - ρ) of the scenario; ``delta`` "spacing" means ``DELTA_SPACING`` x the median
#: nearest-neighbour distance of the candidate poses.
REGIMES = {
    "paper": {"epsilon": 1e-4, "delta": "spacing", "travel_weight": "rho", "cost": "rms",
              "candidates": "selected"},
    "info": {"epsilon": DEFAULT_EPSILON, "delta": DEFAULT_DELTA,
             "travel_weight": DEFAULT_TRAVEL_WEIGHT, "cost": "trace", "candidates": "all"},
}
DELTA_SPACING = 1.5
#: What the paper reports for Fig. 6 / §VI-B (it gives no table): printed next to ours.
PAPER_FIG6 = {
    "rvi_max_horizon": 12,
    "rvi_memory_limit_GB": 4.0,
    "statements": ("RVI: horizons greater than 12 ran out of memory (MacBook Air, 4 GB)",
                   "both methods reach similar summed errors (100 KF runs)",
                   "the cluster DP requires slightly fewer observations than RVI",
                   "the DP's one solve is a policy for every entry point; RVI replans per start"),
}


@dataclasses.dataclass(frozen=True, eq=False)
class Setup:
    """Scenario, solved (translated) local DPs and the sensing model shared by both methods."""

    scenario: Scenario
    local_solutions: list
    local_problems: list
    local_seconds: float
    local_peak_bytes: int
    n_local_solves: int
    rho: float
    gamma: float
    threshold: float
    residual_weight: float = 0.0

    @property
    def means(self):
        return self.scenario.means

    @property
    def n(self):
        return self.local_solutions[0].cov_space.n


@dataclasses.dataclass(frozen=True, eq=False)
class MethodRun:
    """One planned trajectory with its planning cost and Monte-Carlo errors.

    Attributes
    ----------
    name : str
        ``"cluster_dp"`` or ``"rvi"``.
    horizon : int or None
    waypoints : ndarray, shape ``(K + 1, d)``
    targets : ndarray of int, shape ``(K + 1,)``
    observe : ndarray of bool, shape ``(K + 1,)``
    planning_seconds : float
        Total planning time (cluster DP: local DPs + cluster DP; RVI: all plans), s.
    plan_seconds : ndarray
        Per plan (RVI), or the one solve (cluster DP), s.
    peak_mb : float
        Largest tracemalloc peak of one plan (cluster DP: of the whole solve), MiB.
    nodes : int
        RVI: tree nodes kept over all plans; cluster DP: local DP states + cluster states.
    max_plan_nodes : int
        RVI: largest tree of one plan; cluster DP: same as ``nodes``.
    n_plans : int
    length : float
        Travelled distance (length unit).
    finished : ndarray of bool, shape ``(M,)``
        Exact KF covariance along the trajectory (planning model, Q at the prior means) with
        ``λ_max < threshold``.
    finished_planner : ndarray of bool, shape ``(M,)``
        The planner's own notion: RVI = ``finished``; cluster DP = the local DP's projected
        covariance state (Π_C at every step, eq. 2) reached the zero state.
    final_lambda_max : ndarray, shape ``(M,)``
        ``λ_max`` of the exact KF covariances at the end (length unit squared).
    errors : ndarray, shape ``(runs, n_obs + 1)``
        Summed landmark error after ``0..n_obs`` observations (length unit).
    """

    name: str
    horizon: object
    waypoints: np.ndarray
    targets: np.ndarray
    observe: np.ndarray
    planning_seconds: float
    plan_seconds: np.ndarray
    peak_mb: float
    nodes: int
    max_plan_nodes: int
    n_plans: int
    length: float
    finished: np.ndarray = None
    errors: np.ndarray = None
    finished_planner: np.ndarray = None
    final_lambda_max: np.ndarray = None

    @property
    def n_observations(self):
        return int(np.sum(self.observe))

    def error_stats(self):
        """(mean, std) over the runs, each ``(n_obs + 1,)``."""
        return self.errors.mean(axis=0), self.errors.std(axis=0)


@dataclasses.dataclass(frozen=True, eq=False)
class Comparison:
    """Result of :func:`compare_rvi`: the cluster DP run, one RVI run per horizon, parameters.

    ``fidelity`` is the cluster DP's :class:`~planner_core.belief_fidelity.FidelitySummary`
    along its executed trajectory; ``stopped`` the budget that ended the horizon sweep
    (None if every horizon ran)."""

    setup: Setup
    start_pose: int
    start_entry: int
    cluster: MethodRun
    rvi: tuple
    params: dict
    fidelity: object = None
    stopped: str = None


def _scenario(source):
    return source if isinstance(source, Scenario) else load_scenario(source)


def prepare(scenario, rho=None, gamma=None, residual_weight=None):
    """Solve the scenario's local DPs (one per distinct local problem) and translate them.

    ``rho``, ``gamma`` and ``residual_weight`` (running objective only) override the
    scenario's DP settings.

    Returns
    -------
    Setup
    """
    sc = _scenario(scenario)
    if len(sc.landmarks) > MAX_LANDMARKS:
        raise PlannerConfigError("landmarks", f"{len(sc.landmarks)} landmarks; the comparison "
                                 f"treats them as one cluster of at most {MAX_LANDMARKS}")
    dp = dataclasses.replace(sc.dp, **({} if rho is None else {"rho": float(rho)}),
                             **({} if gamma is None else {"gamma": float(gamma)}),
                             **({} if residual_weight is None
                                else {"residual_weight": residual_weight}))   # LocalProblem validates
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        refs, sols, probs = {}, [], []
        for lm in sc.landmarks:
            key = local_key(sc, lm)
            if key not in refs:
                spec = LocalSpec(sc.template(lm.template), lm.heading_deg, float(lm.mean[2]),
                                 lm.covariance, sc.sensor, sc.covariance, dp)
                prob, _ = local_problem(spec)
                refs[key] = (prob, solve_local(prob, tol=dp.tolerance))
            prob, ref = refs[key]
            off = lm.mean[:ref.pose_space.d]
            sols.append(dataclasses.replace(ref, pose_space=ref.pose_space.translated(off)))
            probs.append(prob)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    threshold = min(float(s.cov_space.zero_tolerance) for s in sols)
    return Setup(sc, sols, probs, seconds, peak, len(refs), float(dp.rho), float(dp.gamma),
                 threshold, float(dp.residual_weight))


def _camera_positions(setup, waypoints):
    wp = np.asarray(waypoints, dtype=float)
    if wp.shape[1] == 3:
        return wp
    h = setup.local_solutions[0].pose_space.camera_height
    return np.column_stack([wp, np.full(len(wp), h)])


def _planning_covs(setup, cams, lms):
    """Exact KF covariances (planning model, Q at the prior means) after the observations."""
    covs = np.array(setup.scenario.covariances)[:, :setup.n, :setup.n]
    for c, i in zip(cams, lms):
        q, vis = measurement_covariance(setup.scenario.sensor.camera(), c, setup.means[i],
                                        setup.scenario.sensor.pixel_cov)
        if vis:
            covs[i] = covariance_update(covs[i], q[:setup.n, :setup.n])
    return covs


def _projected_finished(setup, run):
    """Cluster DP: whether each landmark's projected local state reached the zero state."""
    state = [s.prior_index for s in setup.local_solutions]
    for wp, i, obs in zip(run.waypoints, run.targets, run.observe):
        if i < 0 or not obs:
            continue
        sol = setup.local_solutions[i]
        w = int(np.argmin(np.linalg.norm(sol.pose_space.positions - wp, axis=1)))
        state[i] = int(sol.next_cov[state[i], w])
    return np.array(state) == 0


def _finish(setup, run, runs, seed, noise):
    cams = _camera_positions(setup, run.waypoints)[run.observe]
    lms = run.targets[run.observe]
    covs = _planning_covs(setup, cams, lms)
    lam = np.linalg.eigvalsh(covs)[:, -1]
    fin = lam < setup.threshold
    own = _projected_finished(setup, run) if run.name == "cluster_dp" else fin
    errors = monte_carlo_errors(setup, cams, lms, runs, seed, noise)
    return dataclasses.replace(run, finished=fin, finished_planner=own, errors=errors,
                               final_lambda_max=lam)


def run_cluster_dp(setup, start=None):
    """Cluster DP over all landmarks; returns (MethodRun without errors, entry index, pose index).

    ``start``: position ``(d,)`` whose nearest cluster entry point is used (default: the
    scenario's first robot start, else entry 0). Planning time / memory include the local DPs.
    """
    sols = setup.local_solutions
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        sol = solve_cluster(sols, setup.rho, setup.gamma,
                            landmark_ids=setup.scenario.landmark_ids)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    if start is None and setup.scenario.team.robots:
        start = setup.scenario.team.robots[0].start
    if start is None:
        entry = 0
    else:
        st = np.asarray(start, dtype=float).reshape(-1)
        if st.shape != (sol.entry_points.shape[1],) or not np.all(np.isfinite(st)):
            raise PlannerConfigError("start",
                                     f"must be a finite {sol.entry_points.shape[1]}-vector")
        entry = int(np.argmin(np.linalg.norm(sol.entry_points - st, axis=1)))
    tr = sol.trajectories[entry]
    offsets = np.cumsum([0] + [s.pose_space.size for s in sols])
    pose = int(offsets[sol.entry_landmarks[entry]] + sol.entry_poses[entry])
    local_states = sum(s.n_states for s in {id(s.policy): s for s in sols}.values())
    model = build_cluster_model(sols, setup.rho, setup.gamma)           # for the count only
    cluster_states = 2 ** (len(sols) - 1) * sum(int(np.sum(t.steps + 1)) for t in model.tables)
    total = setup.local_seconds + seconds
    run = MethodRun("cluster_dp", None, tr.waypoints, tr.targets, tr.observe, total,
                    np.array([total]), max(setup.local_peak_bytes, peak) / 2 ** 20,
                    local_states + cluster_states, local_states + cluster_states, 1, tr.length)
    return run, entry, pose


def regime_settings(setup, regime="paper", **overrides):
    """RVI settings ``{epsilon, delta, travel_weight, cost, candidates}`` of a regime.

    ``overrides`` with a value other than None replace the regime's; the symbolic values
    of :data:`REGIMES` are resolved for ``setup`` (``"rho"``: ``ρ / (1 - ρ)``,
    ``"spacing"``: :data:`DELTA_SPACING` x the median nearest-neighbour distance between
    the poses of the local spaces).
    """
    if regime not in REGIMES:
        raise PlannerConfigError("regime", f"must be one of {sorted(REGIMES)}, got {regime!r}")
    out = dict(REGIMES[regime])
    out.update({k: v for k, v in overrides.items() if v is not None})
    unknown = set(out) - set(REGIMES["paper"])
    if unknown:
        raise PlannerConfigError("regime", f"unknown RVI settings {sorted(unknown)}")
    if out["travel_weight"] == "rho":
        out["travel_weight"] = setup.rho / (1.0 - setup.rho) if setup.rho < 1.0 else float("inf")
    if out["delta"] == "spacing":
        spacing = []
        for sol in setup.local_solutions[:1]:          # all local spaces are alike here
            d = np.array(sol.distances, dtype=float)
            np.fill_diagonal(d, np.inf)
            spacing.append(float(np.median(d.min(axis=1))))
        out["delta"] = DELTA_SPACING * float(np.median(spacing))
    for k in ("epsilon", "delta", "travel_weight"):
        out[k] = float(out[k])
    return out


def run_rvi(setup, start_pose, horizon, epsilon=DEFAULT_EPSILON, delta=DEFAULT_DELTA,
            travel_weight=None, range_band="local", cost="trace", problem=None, progress=None,
            candidates="all", time_budget=None, memory_budget=None):
    """ε-δ RVI mission from ``start_pose`` (index into the stacked local pose spaces).

    Returns
    -------
    (MethodRun without errors, RviProblem)

    Raises
    ------
    SolverError
        The mission passed ``time_budget`` or a search passed ``memory_budget``.
    """
    if problem is None:
        problem = rvi_problem(setup, travel_weight, range_band, cost)
    mission = rvi_plan(problem, int(start_pose), int(horizon), epsilon, delta, progress=progress,
                       candidates=candidates, time_budget=time_budget,
                       memory_budget=memory_budget)
    per = np.array([p.seconds for p in mission.plans])
    run = MethodRun("rvi", int(horizon), mission.waypoints, mission.targets, mission.observe,
                    float(per.sum()), per, mission.peak_bytes / 2 ** 20,
                    int(sum(p.n_nodes for p in mission.plans)),
                    int(max((p.n_nodes for p in mission.plans), default=0)), len(mission.plans),
                    mission.length)
    return run, problem


def rvi_problem(setup, travel_weight=None, range_band="local", cost="trace"):
    """The :class:`~planner_core.rvi.RviProblem` of a setup (see the module docstring)."""
    sc = setup.scenario
    spaces = [s.pose_space for s in setup.local_solutions]
    if isinstance(range_band, str):
        if range_band != "local":
            raise PlannerConfigError("range_band",
                                     f"must be 'local', None or (lo, hi), got {range_band!r}")
        band = []
        for ps, mu in zip(spaces, setup.means):
            r = np.linalg.norm(ps.camera_positions() - mu, axis=1)
            band.append((float(r.min()), float(r.max())))
        range_band = np.array(band)
    lam = DEFAULT_TRAVEL_WEIGHT if travel_weight is None else float(travel_weight)
    covs = np.array(sc.covariances)[:, :setup.n, :setup.n]
    return build_rvi_problem(spaces, setup.means, covs, sc.sensor.camera(), sc.sensor.pixel_cov,
                             setup.threshold, lam, cost, range_band=range_band)


def monte_carlo_errors(setup, cams, lms, runs=100, seed=0, noise="pixel", quantum_px=1.0):
    """Summed landmark error of ``runs`` KF runs along an observation sequence.

    Parameters
    ----------
    setup : Setup
    cams : array_like, shape ``(K, 3)``
        Rig positions of the observations.
    lms : array_like of int, shape ``(K,)``
        Landmark observed at each.
    runs : int
    seed : int
    noise : {"pixel", "gaussian", "quantized"}
        See :mod:`planner_core.stereo_sim`.
    quantum_px : float
        Pixel grid of ``"quantized"``.

    Returns
    -------
    ndarray, shape ``(runs, K + 1)``
        ``Σ_i |x̂_i - x_i|`` after 0..K observations.
    """
    sc = setup.scenario
    return filter_errors(sc.sensor.camera(), sc.sensor.pixel_cov, sc.means, sc.covariances,
                         cams, lms, runs, seed, noise, quantum_px, n=setup.n)


def compare_rvi(scenario="vi-b-queens", horizons=range(1, 13), epsilon=None, delta=None, runs=100,
                seed=0, noise="pixel", travel_weight=None, range_band="local", start=None,
                rho=None, gamma=None, progress=None, regime="paper", cost=None, candidates=None,
                time_budget=None, memory_budget=None, residual_weight=None):
    """Run the whole §VI-B comparison (see the module docstring).

    Parameters
    ----------
    scenario : str, path, dict or Scenario
    horizons : iterable of int
        RVI horizons (each >= 1).
    epsilon, delta : float, optional
        RVI pruning parameters (default: the regime's).
    runs, seed, noise
        Monte Carlo (the same seed for every trajectory: common random numbers).
    travel_weight : float, optional
        RVI's ``λ`` (default: the regime's).
    range_band : "local", None or (lo, hi)
    start : array_like, shape ``(d,)``, optional
        Position whose nearest entry point is the common start (default: first robot).
    rho, gamma : float, optional
        Override the scenario's cluster-DP parameters.
    residual_weight : float, optional
        Override the scenario's ``dp.residual_weight`` (running objective only).
    progress : callable, optional
        ``progress(label)`` after every finished run.
    regime : {"paper", "info"}
        RVI defaults (:data:`REGIMES`).
    cost, candidates : optional
        RVI cost (``"trace"``, ``"logdet"``, ``"rms"``) and candidate rule (``"all"``,
        ``"selected"``); default: the regime's.
    time_budget, memory_budget : float, optional
        Per-mission planning seconds and per-search bytes; the first horizon that passes
        one ends the sweep (``Comparison.stopped``).

    Returns
    -------
    Comparison
    """
    horizons = [int(h) for h in horizons]
    if not horizons or min(horizons) < 1:
        raise PlannerConfigError("horizons", f"must be integers >= 1, got {horizons!r}")
    setup = prepare(scenario, rho, gamma, residual_weight)
    rv = regime_settings(setup, regime, epsilon=epsilon, delta=delta, travel_weight=travel_weight,
                         cost=cost, candidates=candidates)
    cluster, entry, pose = run_cluster_dp(setup, start)
    cluster = _finish(setup, cluster, runs, seed, noise)
    fidelity, _ = trajectory_fidelity(setup.local_solutions, cluster.waypoints, cluster.targets,
                                      cluster.observe, np.array(setup.scenario.covariances)[
                                          :, :setup.n, :setup.n])
    if progress is not None:
        progress("cluster_dp")
    problem, out, stopped = None, [], None
    for h in horizons:
        try:
            run, problem = run_rvi(setup, pose, h, rv["epsilon"], rv["delta"],
                                   rv["travel_weight"], range_band, rv["cost"], problem=problem,
                                   candidates=rv["candidates"], time_budget=time_budget,
                                   memory_budget=memory_budget)
        except SolverError as exc:
            stopped = str(exc)
            logger.warning("RVI horizon sweep stopped: %s", exc)
            break
        out.append(_finish(setup, run, runs, seed, noise))
        logger.info("RVI T=%d: %.3f s over %d plans, %d observations", h, run.planning_seconds,
                    run.n_plans, run.n_observations)
        if progress is not None:
            progress(f"rvi T={h}")
    if not out:
        raise SolverError(f"no RVI horizon ran within the budgets: {stopped}")
    params = {"scenario": setup.scenario.name, "rho": setup.rho, "gamma": setup.gamma,
              "objective": setup.scenario.dp.objective,
              "residual_weight": setup.residual_weight, "regime": regime,
              "epsilon": rv["epsilon"], "delta": rv["delta"], "runs": int(runs),
              "seed": int(seed), "noise": noise, "travel_weight": rv["travel_weight"],
              "threshold_lambda_max": setup.threshold, "cost": rv["cost"],
              "candidates": rv["candidates"],
              "time_budget_s": None if time_budget is None else float(time_budget),
              "memory_budget_bytes": None if memory_budget is None else float(memory_budget),
              "range_band": None if range_band is None else
              ("local" if isinstance(range_band, str) else list(map(float, range_band))),
              "execute": "whole plan, then replan", "units": setup.scenario.units}
    return Comparison(setup, pose, entry, cluster, tuple(out), params, fidelity, stopped)


def _run_dict(run):
    mean, std = run.error_stats()
    return {"horizon": run.horizon, "planning_seconds": run.planning_seconds,
            "mean_plan_seconds": float(np.mean(run.plan_seconds)),
            "max_plan_seconds": float(np.max(run.plan_seconds)),
            "peak_memory_MB": run.peak_mb, "nodes": run.nodes, "max_plan_nodes": run.max_plan_nodes,
            "plans": run.n_plans, "observations": run.n_observations, "length": run.length,
            "all_finished": bool(np.all(run.finished)),
            "all_finished_planner_model": bool(np.all(run.finished_planner)),
            "final_lambda_max": run.final_lambda_max.tolist(),
            "final_error_mean": float(mean[-1]), "final_error_std": float(std[-1]),
            "error_mean": mean.tolist(), "error_std": std.tolist()}


def comparison_dict(comp):
    """Plain-JSON summary of a :class:`Comparison` (numbers of the table and the figures)."""
    rvi_rows = [_run_dict(r) for r in comp.rvi]
    last = comp.rvi[-1]
    cs = comp.setup.local_solutions[0].cov_space
    fid = None if comp.fidelity is None else comp.fidelity.as_dict()
    return {"params": comp.params, "start_entry": comp.start_entry, "start_pose": comp.start_pose,
            "start_position": comp.cluster.waypoints[0].tolist(),
            "cluster_dp": {**_run_dict(comp.cluster), "local_dp_seconds": comp.setup.local_seconds,
                           "local_solves": comp.setup.n_local_solves,
                           "covariance_states": int(cs.size), "belief_fidelity": fid},
            "rvi": rvi_rows,
            "time_ratio_rvi_over_cluster_at_max_horizon":
                last.planning_seconds / comp.cluster.planning_seconds,
            "max_horizon": last.horizon, "stopped": comp.stopped,
            "paper": {"rvi_max_horizon": PAPER_FIG6["rvi_max_horizon"],
                      "rvi_memory_limit_GB": PAPER_FIG6["rvi_memory_limit_GB"],
                      "statements": list(PAPER_FIG6["statements"])}}
