"""The mission report: per-landmark errors, NEES and 3-sigma bounds, team totals (no ROS).

``summary.json`` (written by ``dhc-mission`` into the run directory, always, also when the
mission did not complete) holds::

    completed            bool: every cluster sensed and every live robot done
    reason               why it did not complete ("" when it did)
    phase                the phase the run ended in (setup, start, mission, teardown, report)
    landmarks            per landmark: id, color, cluster, estimate, truth, error_m,
                         bound_3sigma_m, nees, observations, robots
    mean_error_m, nees_999_quantile_3dof
    total_distance_m, distance_per_robot_m   commanded motion only (navigator's count)
    mission_time_s       first auction round heard -> end of the mission phase, s
    clusters             per cluster: id, landmarks, sensed (bool), sensed_by (robots
                         that declared it completed)
    observations_per_robot, node_deaths, killed_robots, kills (robot, mode and cluster
    when it was killed), exit_codes,
    cpu_seconds_per_node, cpu_percent_per_robot, wall_time_s, clock ("wall")
"""
import numpy as np


def landmark_rows(estimates, truth, bundle):
    """One row per ground-truth landmark with the best estimate any robot has of it.

    Parameters
    ----------
    estimates : dict
        ``{robot: {landmark_id: (mean (3,), cov (3, 3), n_observations, observers)}}``.
    truth : dict
        ``world_truth.json`` (``{"landmarks": [{"id", "position", "color"}, ...]}``).
    bundle : planner_core.bundle.Bundle
    """
    owner_of = {int(lid): int(c.id) for c in bundle.clusters for lid in c.landmark_ids}
    rows = []
    for lm in truth["landmarks"]:
        lid = int(lm["id"])
        gt = np.asarray(lm["position"], dtype=float)
        best = None
        for robot, table in estimates.items():
            if lid in table and (best is None or table[lid][2] > best[2]):
                best = table[lid]
        row = {"id": lid, "color": lm.get("color", ""), "cluster": owner_of.get(lid)}
        if best is None or best[2] == 0:
            row.update({"error_m": None, "bound_3sigma_m": None, "nees": None,
                        "observations": 0, "robots": []})
        else:
            mean, cov, n, observers = best
            err = mean - gt
            row.update({
                "estimate": mean.tolist(),
                "truth": gt.tolist(),
                "error_m": float(np.linalg.norm(err)),
                "bound_3sigma_m": float(3.0 * np.sqrt(np.trace(cov))),
                "nees": float(err @ np.linalg.solve(cov, err)),
                "observations": int(n),
                "robots": sorted(set(observers)),
            })
        rows.append(row)
    return rows


def summarize(monitor, truth, bundle, mission_time_s, deaths):
    """The report of a mission (plain dict, the keys of the module docstring but the run's own).

    Parameters
    ----------
    monitor : MissionMonitor
    truth : dict or None
        Ground truth; None leaves the landmark table empty.
    bundle : planner_core.bundle.Bundle
    mission_time_s : float
    deaths : list of (label, exit code)
    """
    from scipy import stats
    with monitor.lock:
        estimates = {r: dict(t) for r, t in monitor.estimates.items()}
        observations = dict(monitor.observations)
        sensed = set(monitor.sensed)
    rows = landmark_rows(estimates, truth, bundle) if truth is not None else []
    errors = [r["error_m"] for r in rows if r["error_m"] is not None]
    distances = monitor.distance_per_robot()
    sensed_by = monitor.sensed_by()
    return {
        "landmarks": rows,
        "mean_error_m": float(np.mean(errors)) if errors else None,
        "nees_999_quantile_3dof": float(stats.chi2.ppf(0.999, 3)),
        "total_distance_m": float(sum(distances.values())),
        "distance_per_robot_m": distances,
        "mission_time_s": float(mission_time_s),
        "clock": "wall",
        "clusters": [{"id": int(c.id), "landmarks": [int(i) for i in c.landmark_ids],
                      "sensed": int(c.id) in sensed,
                      "sensed_by": sensed_by.get(int(c.id), [])} for c in bundle.clusters],
        "observations_per_robot": observations,
        "node_deaths": [{"node": label, "exit_code": code} for label, code in deaths],
    }


def format_table(summary):
    """The human-readable mission report."""
    lines = [f"{'landmark':>8} {'color':>8} {'cluster':>7} {'error [cm]':>10} {'3sigma [cm]':>11} "
             f"{'NEES':>6} {'obs':>4}  robots"]
    for r in summary.get("landmarks", []):
        if r["error_m"] is None:
            lines.append(f"{r['id']:>8} {r['color']:>8} {str(r['cluster']):>7} {'-':>10} {'-':>11} "
                         f"{'-':>6} {0:>4}  -")
            continue
        lines.append(f"{r['id']:>8} {r['color']:>8} {str(r['cluster']):>7} {100 * r['error_m']:>10.2f} "
                     f"{100 * r['bound_3sigma_m']:>11.2f} {r['nees']:>6.2f} {r['observations']:>4}  "
                     f"{','.join(r['robots'])}")
    me = summary.get("mean_error_m")
    lines.append(f"mean error: {'-' if me is None else f'{100 * me:.2f} cm'}   "
                 f"total distance: {summary.get('total_distance_m', 0.0):.2f} m   "
                 f"mission time: {summary.get('mission_time_s', 0.0):.1f} s")
    for c in summary.get("clusters", []):
        lines.append(f"cluster {c['id']}: landmarks {c['landmarks']} sensed by "
                     f"{', '.join(c['sensed_by']) or '-'}")
    verdict = "completed" if summary.get("completed") else f"NOT completed: {summary.get('reason', '')}"
    lines.append(f"mission {verdict}")
    return "\n".join(lines)
