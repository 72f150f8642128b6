"""``dhc-plan compare-rvi``: §VI-B — cluster DP vs ε-δ RVI on the Queens cluster (Fig. 6).

Prints a table (per RVI horizon: total planning time over all plans, mean time per plan,
peak memory of the largest plan, tree nodes, observations, final summed error mean ± std
over the Monte-Carlo runs; and the cluster DP's row), the cluster DP's belief fidelity
(believed / exact KF ``λmax`` along its trajectory), the budget that ended the horizon
sweep, and what the paper reports for Fig. 6 next to it; writes ``fig6_trajectories.png``,
``fig6_errors.png`` and ``planning_cost.png`` into ``--out``. With ``--json`` stdout holds
exactly one JSON object (:func:`planner_core.rvi_compare.comparison_dict`: ``params``,
``cluster_dp``, ``rvi`` (one row per horizon), ``time_ratio_rvi_over_cluster_at_max_horizon``
...). A progress bar goes to stderr.
"""
import json
import logging
import math
import pathlib
import re
import sys

from ..errors import PlannerConfigError
from ..stereo_sim import NOISES

logger = logging.getLogger(__name__)

NAME = "compare-rvi"
HELP = "§VI-B: cluster DP vs ε-δ RVI (Atanasov et al. 2014) on the Queens cluster (Fig. 6)"
DEFAULT_SCENARIO = "vi-b-queens"


def parse_horizons(text):
    """``"1..12"``, ``"3"`` or ``"1,2,6"`` -> sorted unique list of ints >= 1."""
    text = str(text).strip()
    m = re.fullmatch(r"(\d+)\s*\.\.\s*(\d+)", text)
    try:
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            out = list(range(lo, hi + 1))
        else:
            out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        out = []
    if not out or min(out) < 1:
        raise PlannerConfigError("--horizons", f"expected A..B or a comma list of integers >= 1, "
                                               f"got {text!r}")
    return sorted(set(out))


def _nonneg(text):
    v = float(text)
    if math.isnan(v) or v < 0:
        raise ValueError(text)
    return v


def add_arguments(parser):
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help=f"scenario file or shipped name (default {DEFAULT_SCENARIO})")
    parser.add_argument("--horizons", default="1..12", help="RVI horizons: A..B or a,b,c "
                        "(default 1..12)")
    parser.add_argument("--regime", choices=("paper", "info"), default="paper",
                        help="RVI defaults: 'paper' (finite δ, travel weight ρ/(1-ρ), sqrt-trace "
                             "cost, the selected landmark's poses; default) or 'info' (trace "
                             "cost, no travel weight, δ = inf, all poses)")
    parser.add_argument("--epsilon", type=_nonneg, default=None,
                        help="RVI ε, length^2 (default: the regime's, 1e-4; 'inf' allowed)")
    parser.add_argument("--delta", type=_nonneg, default=None,
                        help="RVI δ, length (default: the regime's; paper: 1.5 x the pose "
                             "spacing, info: inf)")
    parser.add_argument("--travel-weight", type=_nonneg, default=None,
                        help="RVI cost per unit of travel (default: the regime's)")
    parser.add_argument("--cost", choices=("trace", "logdet", "rms"), default=None,
                        help="RVI stage cost g(Σ) (default: the regime's)")
    parser.add_argument("--candidates", choices=("all", "selected"), default=None,
                        help="RVI candidate poses per plan (default: the regime's)")
    parser.add_argument("--time-budget", type=float, default=None,
                        help="stop the horizon sweep at the first mission whose planning "
                             "time passes this many seconds")
    parser.add_argument("--memory-budget-gb", type=float, default=4.0,
                        help="stop the horizon sweep at the first RVI step that would need more "
                             "than this many GiB (default 4, the paper's machine)")
    parser.add_argument("--runs", type=int, default=100, help="Monte-Carlo KF runs (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed")
    parser.add_argument("--noise", choices=NOISES, default="pixel",
                        help="pixel-space noise + triangulation (default), the same rounded to "
                             "the pixel grid ('quantized') or N(0, Q)")
    parser.add_argument("--rho", type=float, default=None, help="override the scenario's rho")
    parser.add_argument("--gamma", type=float, default=None, help="override the scenario's gamma")
    parser.add_argument("--residual-weight", type=float, default=None,
                        help="override the scenario's dp.residual_weight (running objective: "
                             "extra weight of the uncertainty the completing step leaves)")
    parser.add_argument("--json", action="store_true", help="print only a JSON summary on stdout")
    parser.add_argument("--out", default=None,
                        help="directory for the figures (default runs/compare-rvi-<scenario>)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")


def format_table(summary):
    """The text table of :func:`planner_core.rvi_compare.comparison_dict` output."""
    p = summary["params"]
    lines = [f"scenario {p['scenario']}: rho = {p['rho']:g}, gamma = {p['gamma']:g}, objective "
             f"{p.get('objective', 'paper')}"
             f"{', residual weight %g' % p['residual_weight'] if p.get('residual_weight') else ''}"
             f"; RVI regime {p.get('regime', '-')}: eps = "
             f"{p['epsilon']:g}, delta = {p['delta']:g}, travel weight {p['travel_weight']:g}, "
             f"cost {p['cost']}, candidates {p.get('candidates', 'all')}, threshold lambda_max < "
             f"{p['threshold_lambda_max']:.3g} ({p['units']}^2); {p['runs']} MC runs, "
             f"{p['noise']} noise",
             f"start: entry {summary['start_entry']} at "
             f"{[round(x, 2) for x in summary['start_position']]}",
             f"{'method':14} {'plan s':>9} {'s/plan':>8} {'peak MB':>8} {'nodes':>9} "
             f"{'plans':>5} {'obs':>4} {'length':>8} {'thr':>4} {'final error':>17}"]

    def row(name, r):
        fin = "yes" if r["all_finished"] else "no"
        return (f"{name:14} {r['planning_seconds']:9.3f} {r['mean_plan_seconds']:8.3f} "
                f"{r['peak_memory_MB']:8.2f} {r['nodes']:9d} {r['plans']:5d} "
                f"{r['observations']:4d} {r['length']:8.1f} {fin:>4} "
                f"{r['final_error_mean']:8.4f} ± {r['final_error_std']:.4f}")

    cl = summary["cluster_dp"]
    lines.append(row("cluster DP", cl))
    for r in summary["rvi"]:
        lines.append(row(f"RVI T={r['horizon']}", r))
    lines.append(f"cluster DP planning = local DP {cl['local_dp_seconds']:.3f} s "
                 f"({cl['local_solves']} distinct) + cluster DP; its own model reaches the zero "
                 f"state for every landmark: {'yes' if cl['all_finished_planner_model'] else 'no'} "
                 f"('thr' = exact KF lambda_max below the threshold)")
    lines.append(f"RVI time at T={summary['max_horizon']} / cluster DP time = "
                 f"{summary['time_ratio_rvi_over_cluster_at_max_horizon']:.3g}")
    fid = cl.get("belief_fidelity")
    if fid and fid["steps"]:
        lines.append(f"cluster DP belief fidelity over {fid['steps']} observations "
                     f"({cl.get('covariance_states', '?')} covariance states): believed/exact "
                     f"lambda_max max {fid['lambda_max']:.3g}, median {fid['lambda_median']:.3g}, "
                     f"min {fid['lambda_min']:.3g}; trace max {fid['trace_max']:.3g}, median "
                     f"{fid['trace_median']:.3g}; zero state before the exact KF: "
                     f"{fid['zero_early']}")
    if summary.get("stopped"):
        lines.append(f"horizon sweep stopped: {summary['stopped']}")
    paper = summary.get("paper")
    if paper:
        lines.append("paper (Fig. 6, §VI-B; no table is given): "
                     + "; ".join(paper["statements"]))
        lines.append(f"ours: RVI ran up to T={summary['max_horizon']}"
                     + (" (then stopped by a budget)" if summary.get("stopped") else "")
                     + f"; observations DP {cl['observations']} vs RVI "
                     f"{summary['rvi'][-1]['observations']} at T={summary['max_horizon']}; "
                     f"final summed error DP {cl['final_error_mean']:.4g} vs RVI "
                     f"{summary['rvi'][-1]['final_error_mean']:.4g} {p['units']}")
    return "\n".join(lines)


def run(args):
    """Run the command; returns the exit status."""
    from tqdm import tqdm

    from .. import rvi_compare as rc
    horizons = parse_horizons(args.horizons)
    if args.runs < 1:
        raise PlannerConfigError("--runs", f"must be >= 1, got {args.runs}")
    if args.time_budget is not None and not (math.isfinite(args.time_budget) and args.time_budget > 0):
        raise PlannerConfigError("--time-budget", f"must be positive, got {args.time_budget}")
    if not (math.isfinite(args.memory_budget_gb) and args.memory_budget_gb > 0):
        raise PlannerConfigError("--memory-budget-gb", f"must be positive, got "
                                                      f"{args.memory_budget_gb}")
    bar = tqdm(total=1 + len(horizons), desc="compare-rvi", file=sys.stderr, leave=False)

    def progress(label):
        bar.set_postfix_str(label)
        bar.update(1)

    try:
        comp = rc.compare_rvi(args.scenario, horizons, args.epsilon, args.delta, args.runs,
                              args.seed, args.noise, args.travel_weight, rho=args.rho,
                              gamma=args.gamma, progress=progress, regime=args.regime,
                              cost=args.cost, candidates=args.candidates,
                              time_budget=args.time_budget,
                              memory_budget=args.memory_budget_gb * 2 ** 30,
                              residual_weight=args.residual_weight)
    finally:
        bar.close()
    summary = rc.comparison_dict(comp)
    written = []
    if not args.no_figures:
        from ..rvi_plots import plot_errors, plot_planning_cost, plot_trajectories
        out = pathlib.Path(args.out or f"runs/compare-rvi-{comp.setup.scenario.name}")
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "fig6_trajectories.png", out / "fig6_errors.png",
                   out / "planning_cost.png"]
        plot_trajectories(comp, written[0])
        plot_errors(comp, written[1])
        plot_planning_cost(comp, written[2])
        summary["figures"] = [str(p) for p in written]
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_table(summary))
        if written:
            print("figures: " + ", ".join(str(p) for p in written))
    return 0
