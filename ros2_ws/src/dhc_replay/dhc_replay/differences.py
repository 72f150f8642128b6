"""Where a replay and the robot part, pair by pair, and why.

:func:`pair_differences` compares, for every image pair, what the replay fused with the
robot's recorded ``landmarks/observations`` of that pair: the balls (colours) and, for
each ball both fused, the triangulated point. A differing point is explained from the rig
pose the robot recorded with it (``StereoObservation.rig_pose``): the replay finds the
motion-capture sample and pan angle of the bag that give that rig pose, and says whether
the robot used an older sample than the bag holds at the image stamp (its subscription
lost newer ones) or a sample the bag does not hold at all (the recorder lost it).
"""
import bisect
import collections
import math

import numpy as np

from dhc_triangulation.estimator import Fused, pan_from_joint_state, stamp_ns, yaw_of

#: Points (m) and rig translations (m) equal within this are the same measurement.
SAME_M = 1e-9
#: Rig rotations equal within this angle (rad) are the same.
SAME_RAD = 1e-9


def quaternion_matrix(q):
    """Rotation matrix ``(3, 3)`` of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def fused_of_observation(msg):
    """:class:`dhc_triangulation.estimator.Fused` of a decoded StereoObservation."""
    p, rp = msg.point, msg.rig_pose
    return Fused(int(msg.landmark_id), str(msg.color), np.array([p.x, p.y, p.z], dtype=float),
                 np.asarray(msg.covariance, dtype=float).reshape(3, 3),
                 np.asarray(msg.raw_pixels, dtype=float), np.asarray(msg.corrected_pixels, dtype=float),
                 quaternion_matrix(rp.orientation),
                 np.array([rp.position.x, rp.position.y, rp.position.z], dtype=float), stamp_ns(msg.header))


def _angle(r1, r2):
    """Angle (rad) of the rotation between two rotation matrices."""
    c = (float(np.trace(np.asarray(r1).T @ np.asarray(r2))) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


class InputSamples:
    """The bag's motion-capture poses and pan angles of one robot, by stamp.

    Parameters
    ----------
    kinds : dict
        Messages by kind (``pose``, ``joints``) as :func:`dhc_replay.topics.select_robot` gives them.
    decode : callable
        Raw message -> decoded message (or None).
    pan_joint : str
        Name of the pan joint in ``joint_states``.
    """

    def __init__(self, kinds, decode, pan_joint):
        poses, pans = [], []
        for _, raw in kinds.get("pose", []):
            msg = decode(raw)
            if msg is not None:
                poses.append((stamp_ns(msg.header), (msg.pose.position.x, msg.pose.position.y,
                                                     yaw_of(msg.pose.orientation))))
        for _, raw in kinds.get("joints", []):
            msg = decode(raw)
            if msg is not None:
                pan = pan_from_joint_state(msg.name, msg.position, pan_joint)
                if pan is not None:
                    pans.append((stamp_ns(msg.header), pan))
        self.poses = sorted(poses, key=lambda r: r[0])
        self.pans = sorted(pans, key=lambda r: r[0])
        self._pose_stamps = [t for t, _ in self.poses]
        self._pan_stamps = [t for t, _ in self.pans]

    def near(self, which, stamp, window_ns=2_000_000_000):
        """Samples ``[(stamp, value)]`` of ``"pose"`` or ``"pan"`` within ``window_ns`` of ``stamp``."""
        rows, stamps = (self.poses, self._pose_stamps) if which == "pose" else (self.pans, self._pan_stamps)
        lo, hi = bisect.bisect_left(stamps, stamp - window_ns), bisect.bisect_right(stamps, stamp + window_ns)
        return rows[lo:hi]


def explain_value(stamp, mine, theirs, samples, rig_of):
    """Why the replay's point of one ball differs from the robot's (both :class:`Fused`).

    Parameters
    ----------
    stamp : int
        Image stamp, ns.
    mine, theirs : Fused
        The replay's and the robot's measurement of the ball.
    samples : InputSamples
    rig_of : callable
        ``rig_of((x, y, yaw), pan)`` -> rig pose with ``rotation`` (3, 3) and ``translation`` (3,)
        (the estimator's :meth:`rig_pose`).
    """
    dt = float(np.linalg.norm(mine.rig_translation - theirs.rig_translation))
    da = _angle(mine.rig_rotation, theirs.rig_rotation)
    dp = float(np.linalg.norm(mine.point - theirs.point))
    if dt <= SAME_M and da <= SAME_RAD:
        return (f"same rig pose, point {dp * 1e3:.2f} mm apart: the images or the calibration the robot "
                f"used differ from the recorded ones")
    parts = []
    # the replay's pan angle, to find the pose sample that gives the robot's rig translation
    pans = samples.near("pan", stamp)
    replay_pan = next((p for t, p in reversed(pans) if t <= stamp), pans[0][1] if pans else 0.0)
    pose_match = [(t, v) for t, v in samples.near("pose", stamp)
                  if np.linalg.norm(rig_of(v, replay_pan).translation - theirs.rig_translation) <= 1e-7]
    if dt > SAME_M:
        if pose_match:
            t_used = pose_match[-1][0]
            newer = sum(1 for t, _ in samples.near("pose", stamp) if t_used < t <= stamp)
            where = (f"{(stamp - t_used) * 1e-6:.1f} ms before" if t_used <= stamp
                     else f"{(t_used - stamp) * 1e-6:.1f} ms after")
            parts.append(f"the robot used the mocap/pose stamped {where} the image"
                         + (f", while the bag holds {newer} newer sample(s) at or before it: the robot's "
                            f"pose subscription lost them" if newer else ""))
        else:
            near = [t for t, _ in samples.near("pose", stamp, 500_000_000)]
            gaps = np.diff(near) * 1e-6 if len(near) > 1 else np.array([math.nan])
            parts.append(f"the robot used a mocap/pose sample that is not in the bag (the recorder lost it; the "
                         f"bag's samples within 0.5 s of the image are up to {float(np.max(gaps)):.0f} ms apart)")
    if da > SAME_RAD and pose_match:
        pose = pose_match[-1][1]
        if _angle(rig_of(pose, replay_pan).rotation, theirs.rig_rotation) > 1e-7:   # the pan differs too
            pan_match = [t for t, p in pans if _angle(rig_of(pose, p).rotation, theirs.rig_rotation) <= 1e-7]
            if pan_match:
                t_pan = max((t for t in pan_match if t <= stamp), default=pan_match[0])
                where = (f"{(stamp - t_pan) * 1e-6:.1f} ms before" if t_pan <= stamp
                         else f"{(t_pan - stamp) * 1e-6:.1f} ms after")
                parts.append(f"it used the pan angle stamped {where} the image")
            else:
                parts.append("it used a pan angle that is not in the bag (the recorder lost it)")
    detail = "; ".join(parts) if parts else "the robot's rig pose is not one the bag's samples give"
    return (f"rig pose {dt * 1e3:.2f} mm / {math.degrees(da):.3f} deg from the replay's, point "
            f"{dp * 1e3:.2f} mm apart: {detail}")


def _explain(stamp, mine, theirs, samples, rig_of):
    if samples is None or rig_of is None:
        return f"point {float(np.linalg.norm(mine.point - theirs.point)) * 1e3:.2f} mm apart"
    return explain_value(stamp, mine, theirs, samples, rig_of)


def pair_differences(kinds, decode, fused_at, skipped_at, delay_at=None, wait_ns=math.inf, samples=None,
                     rig_of=None, decisions=None):
    """Pairs whose fused observations differ from the recorded ``landmarks/observations``, and why.

    Parameters
    ----------
    kinds : dict
        The robot's messages by kind.
    decode : callable
    fused_at : dict
        Image stamp (ns) -> list of the replay's :class:`Fused` of that pair.
    skipped_at : dict
        Image stamp -> why the replay skipped the pair.
    delay_at : dict, optional
        Image stamp -> how long after its images (ns) the first pose / pan stamped at or
        after it reached the recorder.
    wait_ns : float
        The node's ``input_wait_s``, ns.
    samples : InputSamples, optional
        The bag's poses and pan angles; with ``rig_of``, differing points are explained.
    rig_of : callable, optional
        ``rig_of((x, y, yaw), pan)`` -> rig pose (the estimator's :meth:`rig_pose`).
    decisions : RobotDecisions, optional
        The robot's recorded per-pair decisions: a pair the robot fused nothing from is
        then named with the robot's own outcome.

    Returns
    -------
    list of dict
        ``stamp_ns``, ``replayed`` and ``recorded`` (colours), ``reason``.
    """
    delay_at = {} if delay_at is None else delay_at
    if not kinds.get("observations") and not kinds.get("estimates"):
        return []                          # nothing the robot recorded to compare with
    recorded = collections.defaultdict(list)
    for _, raw in kinds.get("observations", []):
        msg = decode(raw)
        if msg is not None:
            recorded[stamp_ns(msg.header)].append(fused_of_observation(msg))
    first_est = min((raw.log_time_ns for _, raw in kinds.get("estimates", [])), default=None)
    first_obs_log = min((raw.log_time_ns for _, raw in kinds.get("observations", [])), default=None)
    pair_log = {}
    for kind in ("left", "right"):
        for _, raw in kinds.get(kind, []):
            msg = decode(raw)
            if msg is not None:
                t = stamp_ns(msg.header)
                pair_log[t] = max(pair_log.get(t, 0), raw.log_time_ns)
    out = []
    for stamp in sorted(set(fused_at) | set(recorded) | set(skipped_at)):
        mine_f = sorted(fused_at.get(stamp, []), key=lambda f: f.color)
        theirs_f = sorted(recorded.get(stamp, []), key=lambda f: f.color)
        mine, theirs = [f.color for f in mine_f], [f.color for f in theirs_f]
        t_log = pair_log.get(stamp)
        common = [(a, next(b for b in theirs_f if b.color == a.color)) for a in mine_f if a.color in theirs]
        value = [f"{a.color}: {_explain(stamp, a, b, samples, rig_of)}" for a, b in common
                 if float(np.max(np.abs(a.point - b.point))) > SAME_M]
        if mine == theirs:
            if value:
                out.append({"stamp_ns": int(stamp), "replayed": mine, "recorded": theirs, "reason": "; ".join(value)})
            continue
        if stamp in skipped_at and theirs:
            why = f"the replay skipped the pair ({skipped_at[stamp]}) but the robot fused it" + (
                ": the bag lacks inputs the robot received (the recorder missed messages)"
                if skipped_at[stamp].startswith("inputs_late") else "")
        elif theirs and stamp not in pair_log:
            why = "the robot fused a pair whose images are not in the bag"
        elif mine and not theirs and not kinds.get("observations"):
            why = ("the bag holds no landmarks/observations of this robot at all: it fused nothing that was "
                   "recorded (killed, or stopped, before its first observation reached the recorder)")
        elif mine and not theirs and decisions and decisions.outcome(stamp) not in (None, "processed"):
            why = (f"the robot rejected the whole pair ({decisions.outcome(stamp)}) where the replay did not: "
                   f"its pose / pan samples at the stamp differ from the bag's")
        elif mine and not theirs and decisions and decisions.outcome(stamp) == "processed":
            ids = decisions.by_stamp[int(stamp)].fused
            why = (f"the robot fused landmarks {list(ids)} from this pair, but their observations are not in the "
                   f"bag (the recorder lost them)" if ids else
                   "the robot processed the pair and fused nothing from it: its detection, gate or filter "
                   "state differed from the replay's")
        elif mine and not theirs and first_est is not None and t_log is not None and t_log < first_est:
            why = (f"the pair was recorded {(first_est - t_log) * 1e-9:.2f} s before the robot's first "
                   f"landmarks/estimates: its triangulation_kf was not running yet")
        elif mine and not theirs and first_obs_log is not None and t_log is not None and t_log < first_obs_log:
            why = ("recorded before the first landmarks/observations message: the recorder may have "
                   "subscribed to the observations late")
        elif mine and not theirs and stamp in delay_at and delay_at[stamp] > wait_ns:
            why = (f"the pose / pan stamped at or after the pair reached the recorder "
                   f"{delay_at[stamp] * 1e-9:.2f} s after its images (input_wait_s {wait_ns * 1e-9:g} s): the "
                   f"robot probably gave up waiting (inputs_late)")
        elif mine and not theirs:
            why = "the robot fused nothing from this pair (it did not receive it, or its inputs were late)"
        else:
            why = "the replay and the robot fused different balls (a different pose, pan or filter state)" + (
                f"; {'; '.join(value)}" if value else "")
        out.append({"stamp_ns": int(stamp), "replayed": mine, "recorded": theirs, "reason": why})
    return out
