"""Assembly of a bundle manifest (plain JSON data) and its array files from solver results.

The inverse of :mod:`planner_core.bundle_schema`: every key written here is checked
there. Numbers are written as Python floats / ints (JSON round-trips them exactly).
"""
import numpy as np

from .errors import SolverError

__all__ = ["assemble", "scenario_params", "cluster_entry", "local_policy_arrays"]


def _floats(a):
    return np.asarray(a, dtype=float).tolist()


def _finite(name, arr):
    arr = np.asarray(arr)
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise SolverError(f"{name} contains non-finite values")
    return arr


def scenario_params(scenario):
    """The ``params`` block of a manifest (resolved scenario parameters)."""
    s, c, k, t = scenario.sensor, scenario.covariance, scenario.clustering, scenario.team
    cov = {"n_l": c.n_l, "n_a": c.n_a, "n_t": c.n_t, "kappa_l": c.kappa_l,
           "kappa_a": c.kappa_a, "lambda_max": c.lambda_max, "seed": c.seed}
    # the optional rules are recorded when they differ from the paper's (older bundles
    # and bundles built with the defaults keep the same manifest)
    if c.direction_rule != "area":
        cov["direction_rule"] = c.direction_rule
    if c.rounding != "linear":
        cov["rounding"] = c.rounding
    if c.exact_depth:
        cov["exact_depth"] = c.exact_depth
    dp = scenario.dp           # the optional DP rules are recorded when not the defaults
    extra = {k: v for k, v, default in (("objective", dp.objective, "paper"),
                                        ("observe", dp.observe, "destination"),
                                        ("allow_stay", dp.allow_stay, True),
                                        ("residual_weight", dp.residual_weight, 0.0))
             if v != default}
    return {
        **extra,
        "units": scenario.units,
        "dimension": scenario.dimension,
        "rho": scenario.dp.rho,
        "gamma": scenario.dp.gamma,
        "tolerance": scenario.dp.tolerance,
        "covariance": cov,
        "sensor": {"width": s.width, "height": s.height, "focal_px": s.focal_px,
                   "fov_deg": s.fov_deg, "baseline": s.baseline,
                   "min_disparity_px": s.min_disparity_px, "pixel_cov": _floats(s.pixel_cov),
                   "pixel_cov_name": s.pixel_cov_name},
        "clustering": {"max_size": k.max_size, "split": k.split, "axis": k.axis},
        "team": {"comm_range": t.comm_range, "step_length": t.step_length,
                 "robots": [{"id": r.id, "start": _floats(r.start),
                             "pixel_cov": None if r.pixel_cov is None else _floats(r.pixel_cov),
                             "pixel_cov_name": r.pixel_cov_name} for r in t.robots]},
        "outlines": [{"name": o.name, "closed": o.closed, "points": _floats(o.points)}
                     for o in scenario.outlines],
    }


def local_policy_arrays(solution):
    """Arrays of one reference local solution (positions relative to its centre)."""
    ps = solution.pose_space
    visible = getattr(solution, "visible", None)
    arrays = {
        "positions": np.asarray(ps.positions, float) - np.asarray(ps.center, float),
        "boundary": np.asarray(ps.boundary, dtype=np.int32),
        "policy": np.asarray(solution.policy, dtype=np.int32),
        "next_cov": np.asarray(solution.next_cov, dtype=np.int32),
        "info_reward": np.asarray(solution.info_reward, dtype=float),
        "value": np.asarray(solution.value, dtype=float),
        "cov_matrices": np.asarray(solution.cov_space.matrices, dtype=float),
        "visible": (np.ones(ps.size, dtype=bool) if visible is None
                    else np.asarray(visible, dtype=bool)),
    }
    for name, arr in arrays.items():
        _finite(f"local policy {name}", arr)
    return arrays


def cluster_entry(cluster_id, solution):
    """Manifest entry of one :class:`~planner_core.cluster_dp.ClusterSolution`.

    Local target indices are mapped to global landmark ids (-1 stays -1).
    """
    ids = np.asarray(solution.landmark_ids, dtype=np.int64)
    trajectories = []
    for e, tr in enumerate(solution.trajectories):
        local = np.asarray(tr.targets, dtype=np.int64)
        targets = np.where(local >= 0, ids[np.clip(local, 0, None)], -1)
        wp = _finite(f"cluster {cluster_id} trajectory {e} waypoints", tr.waypoints)
        if not np.isfinite(tr.length) or not np.isfinite(tr.value):
            raise SolverError(f"cluster {cluster_id} trajectory {e}: non-finite length or value")
        trajectories.append({
            "entry_index": int(tr.entry_index),
            "waypoints": _floats(wp),
            "targets": [int(x) for x in targets],
            "observe": [bool(x) for x in np.asarray(tr.observe, dtype=bool)],
            "length": float(tr.length),
            "value": float(tr.value),
            "end_point": _floats(tr.end_point),
            "order": [int(ids[i]) for i in getattr(tr, "order", ())],
        })
    return {"id": int(cluster_id), "landmark_ids": [int(x) for x in ids],
            "entry_points": _floats(_finite(f"cluster {cluster_id} entry points",
                                            solution.entry_points)),
            "solve_seconds": float(solution.solve_seconds),
            "n_phi_tables": int(getattr(solution, "n_phi_tables", 0)),
            "trajectories": trajectories}


def assemble(scenario, clusters, key_of, specs, local_results, cluster_solutions, timing):
    """Manifest body (without format/version/digests) and array files of a built bundle.

    Parameters
    ----------
    scenario : Scenario
    clusters : list of ndarray of int
        Landmark row indices of every cluster.
    key_of : list of int
        Local-policy index of every landmark row.
    specs : list of LocalSpec
    local_results : list of (LocalSolution, dict)
        Reference solution and resolved ``{"n_t", "lambda_max"}`` per local policy.
    cluster_solutions : list of ClusterSolution
    timing : dict

    Returns
    -------
    (dict, dict)
        Manifest and ``{relative file: {array name: ndarray}}``.
    """
    d = scenario.dimension
    landmarks = []
    for row, lm in enumerate(scenario.landmarks):
        landmarks.append({"id": int(lm.id), "name": lm.name, "color": lm.color,
                          "mean": _floats(lm.mean), "covariance": _floats(lm.covariance),
                          "template": lm.template, "heading_deg": lm.heading_deg,
                          "local_policy": int(key_of[row]), "center": _floats(lm.mean[:d])})
    policies, arrays = [], {}
    for k, (spec, (sol, info)) in enumerate(zip(specs, local_results)):
        rel = f"arrays/local_{k:03d}.npz"
        arrays[rel] = local_policy_arrays(sol)
        users = [int(lm.id) for row, lm in enumerate(scenario.landmarks) if key_of[row] == k]
        policies.append({
            "id": k, "file": rel, "template": spec.template.name, "kind": sol.pose_space.kind,
            "dimension": int(sol.pose_space.d), "n_poses": int(sol.policy.shape[0]),
            "n_covariances": int(sol.policy.shape[1]), "n_t": int(info["n_t"]),
            "lambda_max": float(info["lambda_max"]), "prior_index": int(sol.prior_index),
            "k_bound": int(sol.k_bound), "iterations": int(getattr(sol, "iterations", 0)),
            "residual": float(getattr(sol, "residual", 0.0)),
            "solve_seconds": float(getattr(sol, "solve_seconds", 0.0)),
            "landmark_ids": users})
    manifest = {
        "scenario": {"name": scenario.name, "source": scenario.source,
                     "document": scenario.document},
        "params": scenario_params(scenario),
        "landmarks": landmarks,
        "local_policies": policies,
        "clusters": [cluster_entry(p, sol) for p, sol in enumerate(cluster_solutions)],
        "timing": {k: float(v) for k, v in timing.items()},
    }
    return manifest, arrays
