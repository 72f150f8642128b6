"""Table I (§VI-A) again: every policy scored by the same rule from the same start (issue 15).

Preset ``paper-vi-a`` (177 views on 6 shells, 20-40 baselines, ρ = 0.001 i.e. the paper's
gain 0.999, γ = 0.99). Optimal policies: the DP on the paper's covariance space
(``paper``), the same without repeated gaining views (``nostay``, §VI-A's adjustment), and
on the stereo space (exact one-view states + covering rounding, ``stereo``), and the paper's
rules on a planar covariance (``planar``: n = 2, Σ0 = I_2, the planar block of Q; the paper's
static 1.31 is one planar view's reward from the start pose, sqrt(2 - 0.2773) = 1.3125, while
the 3-D first view earns sqrt(3 - 0.2781) = 1.650). Heuristics: closer, static, circle,
random (20 seeds), :mod:`planner_core.heuristics`.

Rules (:mod:`planner_core.table_one`): ``model`` (the DP's own tables, the earlier Table I),
``exact`` (eq. 3 on the exact KF covariance, white noise) and ``empirical`` (eq. 3 on the
Monte-Carlo MSE, :data:`RUNS` runs) under the ``pixel``, ``quantized`` (pixel noise, then
the pixel grid) and ``rounded`` (the grid alone) stereo models; horizons 10 steps and the
full discounted horizon (γ^H <= 1e-3, 688 steps).
"""
import dataclasses

import numpy as np

from planner_core.covariance_space import Anchor, CovarianceSpace
from planner_core.heuristics import HEURISTICS, compare, start_pose
from planner_core.kalman import covariance_update
from planner_core.local_dp import measurement_table, solve_local
from planner_core.stereo import planar_block
from planner_core.presets import local_problem
from planner_core.table_one import score_policies

PAPER = {"optimal": 3.15, "closer": 2.75, "static": 1.31, "circle": 1.66, "random": 2.74}
RUNS = 200
RULES = (("exact", "gaussian"), ("empirical", "pixel"), ("empirical", "quantized"),
         ("empirical", "rounded"))
HORIZONS = (10, None)


def _variants():
    base = local_problem("paper-vi-a")
    q, vis = measurement_table(base)
    cfg = dataclasses.replace(base.cov_space.config, direction_rule="uniform", rounding="cover",
                              exact_depth=1)
    stereo = CovarianceSpace(cfg, Anchor(base.prior_cov, q, vis))
    planar = CovarianceSpace(dataclasses.replace(base.cov_space.config, n=2))
    return {"paper": base, "nostay": dataclasses.replace(base, allow_stay=False),
            "stereo": dataclasses.replace(base, cov_space=stereo),
            "planar": dataclasses.replace(base, cov_space=planar, prior_cov=np.eye(2),
                                          planar=True)}


def _first_view_rewards(base):
    """(1 - ρ) sqrt(tr Σ0 - tr Σ1) of one view from the start pose, 3-D and planar."""
    q, _ = measurement_table(base)
    q0 = q[start_pose(base.pose_space)]
    out = {}
    for name, prior, qq in (("3d", np.eye(3), q0), ("planar", np.eye(2), planar_block(q0))):
        post = covariance_update(prior, qq)
        out[name] = float((1.0 - base.rho) * np.sqrt(np.trace(prior) - np.trace(post)))
    return out


def _ranked(scores):
    return sorted(scores, key=lambda k: -scores[k])


def _paper_like(s):
    """optimal > closer ~ random > circle ~ static, optimal / closer >= 1.10."""
    low = max(s["circle"], s["static"])
    return bool(s["optimal"] >= 1.10 * s["closer"] and min(s["closer"], s["random"]) > low
                and abs(s["closer"] - s["random"]) <= 0.15 * s["closer"])


def bench_table_one_rules():
    measured, met_any = {}, []
    for vname, prob in _variants().items():
        sol = solve_local(prob)
        rows = {"model": {k: v.reward for k, v in compare(sol).items()}}
        for rule, noise in RULES:
            for h in HORIZONS:
                sc = score_policies(prob, sol, rule, noise, horizon=h, runs=RUNS)
                key = f"{rule}_{noise}_H{h or 'full'}"
                rows[key] = {k: v.reward for k, v in sc.items()}
        for key, s in rows.items():
            s["optimal_over_closer"] = s["optimal"] / s["closer"]
            s["ranking"] = ">".join(_ranked({k: s[k] for k in ("optimal",) + HEURISTICS}))
            s["paper_like"] = _paper_like(s)
            if s["paper_like"] and key != "model":
                met_any.append(f"{vname}/{key}")
            paper_rank = np.argsort(np.argsort([-PAPER[k] for k in ("optimal",) + HEURISTICS]))
            ours_rank = np.argsort(np.argsort([-s[k] for k in ("optimal",) + HEURISTICS]))
            s["rank_correlation_with_paper"] = float(np.corrcoef(paper_rank, ours_rank)[0, 1])
        measured[vname] = {"rollout_steps": int(sol.rollout(int(np.argmax(sol.pose_space.radii))).k),
                           "covariance_states": int(sol.cov_space.size), "rows": rows}
    q = measured["paper"]["rows"]["empirical_quantized_Hfull"]
    measured["one_view_reward_from_the_start"] = _first_view_rewards(local_problem("paper-vi-a"))
    return {"measured": measured, "baseline": {"paper_table_I": PAPER},
            "ratio": q["optimal_over_closer"],
            "ratio_meaning": "optimal / closer, paper-space DP, empirical rule, quantized stereo, "
                             "full discounted horizon",
            "target": "under the quantization model: optimal > closer ~ random > circle ~ static, "
                      "optimal / closer >= 1.10",
            "paper_like_rows": met_any,
            "met": bool(met_any)}
