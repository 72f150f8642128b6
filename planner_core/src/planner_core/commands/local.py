"""``dhc-plan local``: solve a single-landmark local DP and compare it with Table I.

Prints the Table I comparison (optimal / closer / static / circle / random, discounted
eq. 3 reward from the same start state, next to the paper's values) and writes the
figures ``fig4_rho_sweep.png`` and ``fig5_trajectory.png`` into ``--out``. The default
scores every policy on the DP's own tables; ``--score exact`` (exact KF covariance) or
``--score empirical`` (Monte-Carlo MSE under ``--noise``, e.g. ``quantized`` stereo)
also print Table I scored by that rule for every policy over the same horizon
(:mod:`planner_core.table_one`). With ``--json`` stdout holds exactly one JSON object::

    {"states": int, "solve_seconds": float,
     "rewards": {"optimal": float, "closer": float, "static": float, "circle": float,
                 "random": float},
     "scored": {"rule": str, "noise": str, "horizon": int, "rewards": {...}}   # with --score
    }

Progress bars (tqdm) and logs go to stderr.
"""
import json
import logging
import pathlib
import sys
from dataclasses import replace

import numpy as np

from ..heuristics import HEURISTICS, compare, horizon_cap, start_pose
from ..stereo_sim import NOISES
from ..table_one import score_policies
from ..local_dp import TransitionTables, measurement_table, solve_local
from ..presets import get_preset, local_problem, preset_names

NAME = "local"
HELP = "solve a single-landmark local DP (Sec. III) and compare it with the Table I heuristics"

logger = logging.getLogger(__name__)

#: rho values of the Fig. 4 sweep.
SWEEP_RHOS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 0.99, 0.999)


def add_arguments(parser):
    """Options of ``dhc-plan local``."""
    parser.add_argument("--preset", default="paper-vi-a", choices=preset_names(),
                        help="named problem (default: paper-vi-a)")
    parser.add_argument("--out", default=None,
                        help="directory for the figures (default: runs/local-<preset>)")
    parser.add_argument("--json", action="store_true",
                        help="print only a JSON summary on stdout")
    parser.add_argument("--rho", type=float, default=None,
                        help="override the preset's rho (eq. 3 weight of travel)")
    parser.add_argument("--no-figures", action="store_true",
                        help="skip the rho sweep and the figures")
    parser.add_argument("--tol", type=float, default=1e-9,
                        help="value-iteration tolerance (sup-norm Bellman residual)")
    parser.add_argument("--score", choices=("model", "exact", "empirical"), default="model",
                        help="also score every policy by this rule (default: only the DP's own "
                             "tables); see planner_core.table_one")
    parser.add_argument("--noise", choices=NOISES, default="quantized",
                        help="measurement model of --score empirical (default quantized)")
    parser.add_argument("--horizon", type=int, default=None,
                        help="steps scored by --score (default: gamma^H <= 1e-3)")
    parser.add_argument("--runs", type=int, default=200,
                        help="Monte-Carlo runs of --score empirical (default 200)")


def _sweep(problem, tables, w0, rhos, tol):
    from tqdm import tqdm
    total, reduction, distance = [], [], []
    trace0 = float(np.trace(problem.prior_cov))
    for rho in tqdm(rhos, desc="rho sweep", file=sys.stderr, leave=False):
        sol = solve_local(replace(problem, rho=float(rho)), tol=tol, tables=tables)
        ro = sol.rollout(w0)
        total.append(ro.discounted_reward(sol.gamma))
        reduction.append(trace0 - float(sol.cov_space.traces[ro.covs[-1]]))
        distance.append(ro.length)
    return np.array(total), np.array(reduction), np.array(distance)


def _table(scores, paper, rho):
    paper = dict(paper)
    names = ("optimal",) + HEURISTICS
    lines = [f"Table I (rho = {rho:g}; discounted eq. 3 reward from the same start state)",
             f"{'method':10} {'reward':>12} {'paper':>8}"]
    for name in names:
        s = scores[name]
        extra = f"  (+- {s.reward_std:.3g} over seeds)" if s.reward_std else ""
        ref = f"{paper[name]:8.2f}" if name in paper else f"{'-':>8}"
        lines.append(f"{name:10} {s.reward:12.5g} {ref}{extra}")
    best_h = max(scores[n].reward for n in HEURISTICS)
    ties = [n for n in HEURISTICS if abs(scores[n].reward - scores["optimal"].reward) <= 1e-9]
    verdict = "yes" if scores["optimal"].reward >= best_h - 1e-9 else "NO"
    lines.append(f"optimal >= every heuristic: {verdict}" + (f" (ties: {', '.join(ties)})" if ties else ""))
    return "\n".join(lines)


def _scored_table(scored, paper, rule, noise, horizon):
    paper = dict(paper)
    head = f"noise {noise}, " if rule == "empirical" else ""
    lines = [f"Table I scored by the {rule} rule ({head}{horizon} steps, every policy from the "
             f"same start)", f"{'method':10} {'reward':>12} {'paper':>8}"]
    for name in ("optimal",) + HEURISTICS:
        s = scored[name]
        extra = f"  (+- {s.reward_std:.3g} over seeds)" if s.reward_std else ""
        ref = f"{paper[name]:8.2f}" if name in paper else f"{'-':>8}"
        lines.append(f"{name:10} {s.reward:12.5g} {ref}{extra}")
    if paper:
        lines.append(f"optimal / closer: ours {scored['optimal'].reward / scored['closer'].reward:.3f}"
                     f", paper {paper['optimal'] / paper['closer']:.3f}")
    return "\n".join(lines)


def run(args):
    """Run the command; returns the exit status."""
    from ..errors import PlannerConfigError
    if args.horizon is not None and args.horizon < 1:
        raise PlannerConfigError("--horizon", f"must be >= 1, got {args.horizon}")
    if args.runs < 1:
        raise PlannerConfigError("--runs", f"must be >= 1, got {args.runs}")
    preset = get_preset(args.preset)
    overrides = {} if args.rho is None else {"rho": args.rho}
    problem = local_problem(preset, **overrides)
    sol = solve_local(problem, tol=args.tol)
    q, visible = measurement_table(problem)
    tables = TransitionTables(sol.next_cov, sol.info_reward, sol.distances, q, visible, 0.0,
                              sol.post_trace)
    w0 = start_pose(sol.pose_space)
    scores = compare(sol, w0)
    rewards = {name: float(scores[name].reward) for name in ("optimal",) + HEURISTICS}
    # the paper's reading of rho (see the note printed below), only for its own preset
    alt = None
    if preset.paper_rewards and args.rho is None and sol.rho > 0.5:
        alt_sol = solve_local(replace(problem, rho=1.0 - sol.rho), tol=args.tol, tables=tables)
        alt = (alt_sol, compare(alt_sol, w0))
    scored, horizon = None, None
    if args.score != "model":
        horizon = args.horizon or horizon_cap(sol.gamma, 1e-3)
        scored = score_policies(problem, sol, args.score, args.noise, horizon=horizon,
                                runs=args.runs, w0=w0)
    if args.json:
        doc = {"states": int(sol.n_states), "solve_seconds": float(sol.solve_seconds),
               "rewards": rewards}
        if scored is not None:
            doc["scored"] = {"rule": args.score, "noise": args.noise, "horizon": int(horizon),
                             "rewards": {k: float(v.reward) for k, v in scored.items()}}
        print(json.dumps(doc))
    else:
        ro = scores["optimal"].rollout
        print(f"preset {preset.name}: {preset.description}")
        print(f"states: {sol.n_states} (N_W = {sol.pose_space.size} x N_C = {sol.cov_space.size}); "
              f"solved in {sol.solve_seconds:.3f} s ({sol.iterations} ordered sweep(s), "
              f"Bellman residual {sol.residual:.2g}); Prop. IV.1 bound K = {sol.k_bound}")
        print(f"start: pose {w0} at {np.round(sol.pose_space.positions[w0], 2).tolist()} "
              f"(range {sol.pose_space.radii[w0]:g}) with Sigma_0; optimal rollout: k = {ro.k} steps, "
              f"length {ro.length:.3g}, final trace {sol.cov_space.traces[ro.covs[-1]]:.3g}")
        print(_table(scores, preset.paper_rewards, sol.rho))
        if alt is not None:
            print(f"\nnote: eq. 3 read literally with rho = {sol.rho:g} weighs travel "
                  f"{sol.rho / (1.0 - sol.rho):.0f}x more than information, so staying put is optimal. "
                  f"The paper calls rho the 'uncertainty reduction gain'; its Table I magnitudes fit "
                  f"eq. 3 with rho = 1 - {sol.rho:g} = {alt[0].rho:g}:")
            print(_table(alt[1], preset.paper_rewards, alt[0].rho))
        if scored is not None:
            print()
            print(_scored_table(scored, preset.paper_rewards, args.score, args.noise, horizon))
    if not args.no_figures:
        from ..local_plots import plot_rho_sweep, plot_trajectory
        out = pathlib.Path(args.out or f"runs/local-{preset.name}")
        out.mkdir(parents=True, exist_ok=True)
        total, red, dist = _sweep(problem, tables, w0, SWEEP_RHOS, args.tol)
        written = [out / "fig4_rho_sweep.png", out / "fig5_trajectory.png"]
        plot_rho_sweep(SWEEP_RHOS, total, red, dist, written[0])
        plot_trajectory(sol, scores["optimal"].rollout, written[1], prior_cov=problem.prior_cov, q=q)
        if alt is not None:
            written.append(out / f"fig5_trajectory_rho{alt[0].rho:g}.png")
            plot_trajectory(alt[0], alt[1]["optimal"].rollout, written[-1],
                            prior_cov=problem.prior_cov, q=q)
        if not args.json:
            print("figures: " + ", ".join(str(p) for p in written))
    return 0
