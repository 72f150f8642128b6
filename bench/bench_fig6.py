"""Fig. 6 / §VI-B again: the cluster DP with a stereo covariance space vs ε-δ RVI in the
paper's regime, on the Queens cluster (issue 15).

Ours: ``vi-b-queens-stereo`` (the vi-b-queens statues, shells, sensor, prior, ρ = 0.001 and
γ = 0.999, with exact one-view states, covering rounding, the running objective and residual
weight κ = 3; see the scenario file). Reference rows: the shipped ``vi-b-queens`` (paper
objective, eq. 3) and the stereo scenario at every κ of :data:`RESIDUAL_WEIGHTS` (κ = 0 is
RVI's own objective: the completing step is charged once).

RVI: :data:`planner_core.rvi_compare.REGIMES` ``"paper"`` — cost ``Σ sqrt(tr Σ_t) + λψ`` with
``λ = ρ / (1 - ρ)``, δ = 1.5 x the pose spacing, ε = 1e-4 m², candidates = the selected
statue's shells, from the same start, horizons :data:`HORIZONS` until a mission's planning
passes :data:`TIME_BUDGET_S` or a search step would pass :data:`MEMORY_BUDGET` (the paper's
4 GB). Both stop at the same completion threshold (λmax < 2.8e-4 m²). Monte Carlo: 100 KF
runs with pixel noise and triangulation, common random numbers.

Planning time over every start: the DP's one solve is a policy for all 125 cluster entry
points; RVI is run from *every* entry point (actually run) at :data:`ALL_ENTRIES_HORIZON`,
the largest horizon whose missions fit the all-entries budget.
"""
import time

import numpy as np

from planner_core import rvi_compare as rc
from planner_core.belief_fidelity import trajectory_fidelity
from planner_core.cluster_dp import solve_cluster
from planner_core.errors import SolverError

HORIZONS = (1, 2, 3, 4, 6, 8, 12)
TIME_BUDGET_S = 300.0
MEMORY_BUDGET = 4 * 2 ** 30
ALL_ENTRIES_HORIZON = 1
RUNS = 100
RESIDUAL_WEIGHTS = (0.0, 1.0, 3.0, 10.0)


def _row(run):
    mean, std = run.error_stats()
    return {"observations": run.n_observations, "length_m": run.length,
            "final_error_mean_m": float(mean[-1]), "final_error_std_m": float(std[-1]),
            "planning_seconds": run.planning_seconds, "peak_memory_MB": run.peak_mb,
            "nodes": run.nodes, "max_plan_nodes": run.max_plan_nodes, "plans": run.n_plans,
            "below_threshold_exact_kf": int(np.sum(run.finished))}


def _dp(name, residual_weight=None):
    setup = rc.prepare(name, residual_weight=residual_weight)
    run, _, pose = rc.run_cluster_dp(setup)
    run = rc._finish(setup, run, RUNS, 0, "pixel")
    fid, _ = trajectory_fidelity(setup.local_solutions, run.waypoints, run.targets, run.observe,
                                 np.array(setup.scenario.covariances)[:, :setup.n, :setup.n])
    out = _row(run)
    out.update({"covariance_states": int(setup.local_solutions[0].cov_space.size),
                "local_dp_seconds": setup.local_seconds,
                "fidelity": fid.as_dict()})
    return setup, run, pose, out


def bench_fig6_queens_stereo_dp_vs_rvi_paper_regime():
    setup, dp_run, pose, ours = _dp("vi-b-queens-stereo")
    _, _, _, shipped = _dp("vi-b-queens")
    by_weight = {f"{k:g}": _dp("vi-b-queens-stereo", k)[3] for k in RESIDUAL_WEIGHTS}
    rv = rc.regime_settings(setup, "paper")
    problem, rows, stopped = None, {}, None
    for h in HORIZONS:
        try:
            run, problem = rc.run_rvi(setup, pose, h, rv["epsilon"], rv["delta"],
                                      rv["travel_weight"], "local", rv["cost"], problem=problem,
                                      candidates=rv["candidates"], time_budget=TIME_BUDGET_S,
                                      memory_budget=MEMORY_BUDGET)
        except SolverError as exc:
            stopped = f"T={h}: {exc}"
            break
        rows[h] = _row(rc._finish(setup, run, RUNS, 0, "pixel"))
    last = max(rows)
    # every entry point, actually run, at ALL_ENTRIES_HORIZON
    sol = solve_cluster(setup.local_solutions, setup.rho, setup.gamma)
    offsets = np.cumsum([0] + [s.pose_space.size for s in setup.local_solutions])
    t0 = time.perf_counter()
    entry_seconds = []
    for j in range(len(sol.entry_points)):
        start = int(offsets[sol.entry_landmarks[j]] + sol.entry_poses[j])
        r, _ = rc.run_rvi(setup, start, ALL_ENTRIES_HORIZON, rv["epsilon"], rv["delta"],
                          rv["travel_weight"], "local", rv["cost"], problem=problem,
                          candidates=rv["candidates"])
        entry_seconds.append(r.planning_seconds)
    all_wall = time.perf_counter() - t0
    measured = {"dp": ours, "dp_residual_weight": setup.residual_weight,
                "dp_by_residual_weight": by_weight, "dp_shipped_vi_b_queens": shipped,
                "threshold_lambda_max_m2": setup.threshold}
    baseline = {"rvi_settings": rv, "rvi_by_horizon": {str(h): r for h, r in rows.items()},
                "rvi_largest_horizon": last, "stopped": stopped,
                "rvi_all_entries_horizon": ALL_ENTRIES_HORIZON,
                "rvi_all_entries_count": len(entry_seconds),
                "rvi_all_entries_planning_seconds": float(np.sum(entry_seconds)),
                "rvi_all_entries_wall_seconds": all_wall}
    best = rows[last]
    err_ok = ours["final_error_mean_m"] <= best["final_error_mean_m"]
    obs_ok = ours["observations"] <= best["observations"]
    fid_ok = ours["fidelity"]["worst_factor"] <= 2.0
    ratio = float(np.sum(entry_seconds)) / ours["planning_seconds"]
    measured.update({"error_ratio_dp_over_rvi": ours["final_error_mean_m"] / best["final_error_mean_m"],
                     "observation_ratio_dp_over_rvi": ours["observations"] / best["observations"],
                     "fidelity_worst_factor": ours["fidelity"]["worst_factor"]})
    return {"measured": measured, "baseline": baseline, "ratio": ratio,
            "ratio_meaning": f"RVI planning seconds from all {len(entry_seconds)} entry points "
                             f"(actually run) at T={ALL_ENTRIES_HORIZON} / cluster DP planning "
                             f"seconds (local DPs + cluster DP, one solve for every entry)",
            "target": "cluster DP final summed error <= RVI's (largest horizon within the "
                      "budget) with no more observations, believed lambda_max within 2x of the "
                      "exact KF on every executed step",
            "met": bool(err_ok and obs_ok and fid_ok)}
