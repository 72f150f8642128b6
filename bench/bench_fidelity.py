"""Belief fidelity of covariance-space options on the Queens local space (issue 15).

One local DP of the ``vi-b-queens`` statue (177 views on 6 shells, 20-40 m, ρ = 0.001,
γ = 0.999, prior 1 m² I) per option:

``paper``      the paper's rules: §VI-A sizes (N_L 6, N_A 3, N_T 98), area rule, linear rounding
``shipped``    vi-b-queens: uniform directions, log rounding
``ladder``     ratio levels down to 1e-4 and a finer L: N_A 8 (κ_A 9), N_L 12 (κ_L 8.18, the
               same min L), uniform, log
``stereo``     vi-b-queens-stereo: the paper's grid, uniform, cover rounding, exact one-view states

For each: covariance states, local states, local solve seconds, and the believed/exact KF
``λmax`` and trace ratios (max / median / min, and the worst factor either way)
(a) along the optimal local rollouts from every entry point, for the paper objective and the
running objective, and (b) along 200 random 4-view sequences (seed 0), a stress test of
the space independent of any policy.
"""
import dataclasses
import time

import numpy as np

from planner_core.belief_fidelity import belief_trace, local_fidelity, summarize
from planner_core.bundle_build import LocalSpec, local_problem
from planner_core.local_dp import TransitionTables, solve_local
from planner_core.scenario import load_scenario

OPTIONS = {
    "paper": {"direction_rule": "area", "rounding": "linear"},
    "shipped": {},
    "ladder": {"n_a": 8, "kappa_a": 9.0, "n_l": 12, "kappa_l": 7.5 * 12 / 11},
    "stereo": {"rounding": "cover", "exact_depth": 1},
}


def _problem(option):
    sc = load_scenario("vi-b-queens")
    cov = dataclasses.replace(sc.covariance, **OPTIONS[option])
    lm = sc.landmarks[0]
    spec = LocalSpec(sc.template(lm.template), lm.heading_deg, float(lm.mean[2]), lm.covariance,
                     sc.sensor, cov, sc.dp)
    return local_problem(spec)[0]


def bench_belief_fidelity_queens_options():
    rng = np.random.default_rng(0)
    measured = {}
    seqs = None
    for name in OPTIONS:
        t0 = time.perf_counter()
        prob = _problem(name)
        tables = TransitionTables.build(prob)
        out = {"covariance_states": int(prob.cov_space.size),
               "local_states": int(prob.cov_space.size * prob.pose_space.size)}
        for objective in ("paper", "running"):
            sol = solve_local(dataclasses.replace(prob, objective=objective), tables=tables)
            summ, traces = local_fidelity(sol, sigma0=prob.prior_cov)
            out[f"{objective}_solve_seconds"] = sol.solve_seconds
            out[f"{objective}_rollout"] = {**summ.as_dict(),
                                           "mean_views": float(np.mean([t.states.size
                                                                        for t in traces]))}
        out["build_seconds"] = time.perf_counter() - t0
        vis = np.flatnonzero(sol.visible)
        if seqs is None:
            seqs = [rng.choice(vis, size=4) for _ in range(200)]
        rnd = summarize([belief_trace(sol, s, sigma0=prob.prior_cov) for s in seqs])
        out["random_4_views"] = rnd.as_dict()
        measured[name] = out
    st = measured["stereo"]
    worst = st["running_rollout"]["worst_factor"]          # vi-b-queens-stereo: running objective
    base = measured["paper"]["paper_rollout"]["worst_factor"]
    return {"measured": measured, "baseline": {"paper_rules_worst_factor": base},
            "ratio": base / worst,
            "ratio_meaning": "worst believed/exact lambda_max factor along the local rollouts: "
                             "paper rules (paper objective) / stereo option with the running "
                             "objective (the vi-b-queens-stereo configuration)",
            "target": "believed lambda_max within 2x of the exact KF on every executed step "
                      "(stereo option, running objective as in vi-b-queens-stereo; the stereo "
                      "option under the paper objective is reported, not targeted)",
            "met": bool(worst <= 2.0)}
