"""A make-up view for a landmark whose planned views of a busy trajectory all failed.

The cluster DP may plan a single view of a landmark (it judged one stereo view enough).
When that view fails on the robot (a ball behind it in the line of sight, the prior far
off), the landmark would leave the cluster with no measurement at all. After the
trajectory the navigator views each such landmark once more, from another waypoint of the
same trajectory at a range the plan itself uses.
"""
import math

import numpy as np


def planned_view_ranges(waypoints, observe, targets, positions):
    """Distances (m) from each observing waypoint to the landmark it observes.

    Parameters
    ----------
    waypoints : ndarray, shape ``(N, 2)``
    observe : ndarray of bool, shape ``(N,)``
    targets : ndarray of int, shape ``(N,)``
        Landmark observed at each waypoint (-1: none).
    positions : dict
        ``{landmark id: (x, y[, z])}`` m; targets without a position are left out.

    Returns
    -------
    ndarray, shape ``(K,)``
    """
    out = [math.dist(w[:2], positions[int(t)][:2]) for w, o, t in zip(np.asarray(waypoints, float), observe, targets)
           if o and int(t) in positions]
    return np.asarray(out, float)


def makeup_waypoint(waypoints, landmark_xy, view_ranges, failed, position, slack=0.1):
    """Index of the waypoint to view a landmark from again, or None.

    Parameters
    ----------
    waypoints : ndarray, shape ``(N, 2)``
        The trajectory's waypoints, m.
    landmark_xy : sequence of 2 floats
        The landmark's current estimate (x, y), m.
    view_ranges : ndarray, shape ``(K,)``
        The trajectory's planned viewing ranges (:func:`planned_view_ranges`), m.
    failed : set of int
        Waypoints where viewing it failed already (never chosen again).
    position : sequence of 2 floats
        Where the robot is, m; the nearest candidate is chosen.
    slack : float
        Relative margin on the range window, e.g. 0.1 = 10 %.

    Returns
    -------
    int or None
        The waypoint nearest to ``position`` whose distance to the landmark lies within
        ``[min(view_ranges) (1 - slack), max(view_ranges) (1 + slack)]``, not in
        ``failed``; None if there is none.
    """
    view_ranges = np.asarray(view_ranges, float)
    if view_ranges.size == 0:
        return None
    waypoints = np.asarray(waypoints, float).reshape(-1, 2)
    dist = np.linalg.norm(waypoints - np.asarray(landmark_xy, float)[:2], axis=1)
    lo, hi = view_ranges.min() * (1.0 - slack), view_ranges.max() * (1.0 + slack)
    best, best_d = None, math.inf
    for k in range(len(waypoints)):
        if k in failed or not lo <= dist[k] <= hi:
            continue
        d = math.dist(waypoints[k], position[:2])
        if d < best_d:
            best, best_d = k, d
    return best
