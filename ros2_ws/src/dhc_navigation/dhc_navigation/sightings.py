"""Where the triangulation last *saw* a ball it could not measure (``landmarks/sightings``).

A ball cut by the image border, partly occluded or seen by one camera only is not fused,
but its column in the image says where it is. When the rig was pointed at a prior mean
that is off by more than the stereo pair's narrow common field of view allows (at 0.3 m a
6-px ball on 53-px images keeps the pair only within about 14 degrees), pointing again at
the same place, or a little beside it, fails again; pointing at the sighting does not.
"""
import math

import numpy as np

from .controller import wrap_angle


class SightingMemory:
    """The latest sighting of each landmark, with its image stamp.

    Parameters
    ----------
    max_age_s : float
        A sighting older than this (image stamp against ``now``) is no longer used, s.
    """

    def __init__(self, max_age_s=10.0):
        self.max_age_s = float(max_age_s)
        self._latest = {}                       # landmark id -> (stamp s, point (3,), reason)

    def add(self, landmark_id, stamp_s, point, reason=""):
        """Keep a sighting; non-finite points and ones older than the kept one are dropped.

        Returns
        -------
        bool
            Whether it was kept.
        """
        point = np.asarray(point, float)
        if point.shape != (3,) or not np.all(np.isfinite(point)) or not math.isfinite(stamp_s):
            return False
        kept = self._latest.get(int(landmark_id))
        if kept is not None and stamp_s < kept[0]:
            return False
        self._latest[int(landmark_id)] = (float(stamp_s), point, str(reason))
        return True

    def since(self, landmark_id, t0_s, now_s):
        """``(point (3,), reason)`` of the landmark's sighting in an image stamped at or
        after ``t0_s`` and at most ``max_age_s`` before ``now_s``; None if there is none."""
        kept = self._latest.get(int(landmark_id))
        if kept is None or kept[0] < t0_s or now_s - kept[0] > self.max_age_s:
            return None
        return kept[1].copy(), kept[2]


def pan_goal(pose, rig_forward_m, target):
    """Pan angle (rad, wrapped to [-pi, pi]) that points the rig of a robot at planar pose
    ``(x m, y m, yaw rad)``, its pan axis ``rig_forward_m`` ahead of the centre, at ``target``
    (x, y[, z]) m."""
    x, y, yaw = pose
    fx = x + rig_forward_m * math.cos(yaw)
    fy = y + rig_forward_m * math.sin(yaw)
    return wrap_angle(math.atan2(target[1] - fy, target[0] - fx) - yaw)
