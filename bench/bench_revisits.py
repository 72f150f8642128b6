"""Evidence for the cluster DP's action set: what revisits of left landmarks could gain (issue 15).

:mod:`planner_core.cluster_dp` offers switches to unvisited landmarks only; the paper's
eq. 11 offers a switch to every other landmark. :func:`planner_core.cluster_revisits.revisit_gap`
bounds from above what the paper's larger action set could gain
(``V_ours <= V_paper <= V_relaxed``, paper objective) from every entry point of the full mask.

Instances: the §VII lab-like M = 8 cluster of :mod:`bench_cluster_dp` (ρ = 0.01, γ = 0.9) and
the §VI-B Queens cluster ``vi-b-queens`` (8 statues, ρ = 0.001, γ = 0.999).
"""
import importlib.util
import pathlib
import time

from planner_core import rvi_compare as rc
from planner_core.cluster_revisits import revisit_gap

HERE = pathlib.Path(__file__).resolve().parent


def _lab_module():
    spec = importlib.util.spec_from_file_location("bench_cluster_dp", HERE / "bench_cluster_dp.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _gap(sols, rho, gamma):
    t0 = time.perf_counter()
    g = revisit_gap(sols, rho, gamma)
    return {"entry_points": int(g.ours.size), "max_gap": g.max_gap,
            "max_relative_gap": g.max_relative_gap, "max_value_ours": float(g.ours.max()),
            "seconds": time.perf_counter() - t0}


def bench_cluster_revisit_gap():
    lab = _lab_module()
    measured = {"lab_m8": _gap(lab.local_solutions(lab.lab_layout_m8()), lab.RHO, lab.GAMMA)}
    setup = rc.prepare("vi-b-queens")
    measured["queens"] = _gap(setup.local_solutions, setup.rho, setup.gamma)
    worst = max(m["max_relative_gap"] for m in measured.values())
    return {"measured": measured, "baseline": None, "ratio": worst,
            "ratio_meaning": "largest relative value gap (relaxed - ours) / |ours| over every "
                             "entry point of both clusters: an upper bound on what the paper's "
                             "switches to already-left landmarks could gain",
            "target": "restricting switches to unvisited landmarks loses < 1e-6 (relative) "
                      "on the lab and Queens clusters",
            "met": bool(worst < 1e-6)}
