"""Which recorded image pairs the robot used, decided as ``triangulation_kf`` decides them.

The node decides a pair only from inputs stamped at or before it, once a pose and a pan
angle stamped at or after it have arrived (``input_wait_s``, like a tf2 message filter),
so the same inputs give the same decisions; :func:`image_pairs` makes them from the
stamps of a bag. :func:`robot_ready_ns` finds the pairs the robot provably never fused
(recorded before it ran); :mod:`dhc_replay.differences` names, pair by pair, where a
replay and the robot's recorded observations part, and why.
"""
import math

import numpy as np

from dhc_triangulation.estimator import StampedHistory, image_to_array, pan_from_joint_state, stamp_ns, yaw_of


def image_array(msg):
    """BGR uint8 array ``(H, W, 3)`` of a decoded ``Image`` or ``CompressedImage`` (PNG, JPEG, ...).

    Raises
    ------
    ValueError
        Unsupported encoding, inconsistent size, or compressed data that does not decode.
    """
    if hasattr(msg, "encoding"):
        return image_to_array(msg)
    import cv2
    data = np.frombuffer(bytes(np.asarray(msg.data, dtype=np.uint8).ravel()), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise ValueError(f"compressed image ({msg.format!r}, {data.size} bytes) does not decode")
    return np.ascontiguousarray(img)


def _pose_value(msg):
    return msg.pose.position.x, msg.pose.position.y, yaw_of(msg.pose.orientation)


def robot_ready_ns(kinds, decode, params, margin_s=1.0):
    """Receive time (ns) before which the robot had fused nothing from any pair, or None.

    The node publishes its estimates at 1 Hz from its start. The last recorded message in
    which every filter still holds only its prior (``n_observations == 0``) proves that
    the robot had fused no observation by then; a pair it processed completes at most
    ``input_wait_s`` before it is decided, so every pair recorded more than
    ``input_wait_s + margin_s`` before that message was fused by nothing on the robot
    (it was captured before the robot's ``triangulation_kf`` ran or had matched the
    cameras). The replay skips those (``before_robot_ready``).
    """
    last = None
    for _, raw in kinds.get("estimates", []):
        msg = decode(raw)
        if msg is None or not len(msg.estimates):
            continue
        if any(int(e.n_observations) for e in msg.estimates):
            break
        last = raw.log_time_ns
    if last is None:
        return None
    return last - int((float(params.get("input_wait_s", 1.0)) + margin_s) * 1e9)


def image_pairs(setup, kinds, decode, skipped, pacer, pose_lookup="stamp", skipped_at=None, robot_ready_ns=None,
                input_delays=None, fused_by_robot=(), decisions=None):
    """The usable image pairs of one robot, as the node would have processed them.

    Feeds the mocap poses and pan angles (the ``pan_joint`` entry of ``joint_states``, by
    name) into stamped histories (every sample by stamp, or in bag order for
    ``pose_lookup="recorded"``), pairs left/right images by stamp, and skips (counting the
    reason in ``skipped``, and by stamp in ``skipped_at``) the pairs the node would not
    have used: no pose or pan stamped at or after the pair in the rest of a bag that goes
    on for longer than the node's ``input_wait_s`` (``inputs_late``; a late arrival is
    not judged, the recorder's receive times are not the node's), no pose (``no_pose``), imaged
    while the rig moved (``rig_moving``), malformed images (``bad_image``) and unpaired
    images (``unpaired_image``), and the pairs completed before ``robot_ready_ns``
    (receive time, ns; :func:`robot_ready_ns`) that the robot provably fused nothing from
    (``before_robot_ready``; never a pair in ``fused_by_robot``, the stamps of its
    recorded observations). With ``decisions`` (:class:`dhc_replay.decisions.RobotDecisions`,
    the robot's own records), the pairs whose recorded decision depended on arrival times
    are skipped as recorded (``robot_inputs_late``, ``robot_unpaired_image``,
    ``robot_not_received``). Rectifies when the calibration needs it.

    Yields
    ------
    (stamp_ns, left, right, robot_pose, pan)
        Rectified BGR arrays, ``(x m, y m, yaw rad)`` and the pan angle (rad).
    """
    from dhc_hardware.camera.base import StereoFrame
    skipped_at = {} if skipped_at is None else skipped_at
    joint = setup.params.get("pan_joint", "pan_joint")
    wait_ns = float(setup.params.get("input_wait_s", math.inf)) * 1e9
    poses, pans = StampedHistory(), StampedHistory()
    arrivals = {"pose": [], "joints": []}         # (stamp, receive time) of every usable sample
    rows = []
    for kind in ("pose", "joints"):
        for _, raw in kinds.get(kind, []):
            msg = decode(raw)
            if msg is None:
                continue
            value = _pose_value(msg) if kind == "pose" else pan_from_joint_state(msg.name, msg.position, joint)
            if value is not None:
                rows.append((stamp_ns(msg.header), kind, value, raw.log_time_ns))
                arrivals[kind].append((stamp_ns(msg.header), raw.log_time_ns))
    ready_at = {k: _first_arrival_at_or_after(v) for k, v in arrivals.items()}
    bag_end = max((raw.log_time_ns for rows_ in kinds.values() for _, raw in rows_), default=0)
    events = []
    if pose_lookup == "stamp":
        # every sample of the bag, in stamp order, whenever the recorder received it
        poses.horizon_ns = pans.horizon_ns = math.inf
        for t, kind, value, _ in sorted(rows, key=lambda r: r[0]):
            (poses if kind == "pose" else pans).add(t, value)
    else:
        events = [(i, kind, raw) for kind in ("pose", "joints") for i, raw in kinds.get(kind, [])]
    events += [(i, 0, raw) for i, raw in kinds.get("left", [])] + [(i, 1, raw) for i, raw in kinds.get("right", [])]
    events.sort(key=lambda e: e[0])
    pending = {}
    cam = setup.camera

    def skip(reason, key):
        skipped[reason] += 1
        skipped_at[key] = reason

    for index, kind, raw in events:
        msg = decode(raw)
        if msg is None:
            continue
        if kind == "pose":
            poses.add(stamp_ns(msg.header), _pose_value(msg))
            continue
        if kind == "joints":
            value = pan_from_joint_state(msg.name, msg.position, joint)
            if value is not None:
                pans.add(stamp_ns(msg.header), value)
            continue
        key = stamp_ns(msg.header)
        pair = pending.setdefault(key, [None, None, 0])
        pair[kind] = msg
        pair[2] = max(pair[2], raw.log_time_ns)
        if pair[0] is None or pair[1] is None:
            continue
        del pending[key]
        pacer.wait(raw.log_time_ns)
        if input_delays is not None:
            input_delays[key] = max((ready_at[k](key) - pair[2] for k in ("pose", "joints") if arrivals[k]),
                                    default=0)
        honoured = decisions.honoured(key) if decisions else None
        if honoured is not None:
            skip(honoured[0], key)
            skipped_at[key] = honoured[1]
            continue
        records_complete = decisions is not None and decisions.complete   # then a missing record = not received
        if robot_ready_ns is not None and pair[2] < robot_ready_ns and key not in fused_by_robot and \
                not records_complete:
            skip("before_robot_ready", key)
            continue
        # The node waits (input_wait_s) for a pose and a pan stamped at or after the pair.
        # Only their absence is decidable from the bag: the recorder's receive times lag
        # the node's by an unknown amount under load, so a late arrival is not judged here
        # (a pair that differs for that reason is named by differences.pair_differences).
        late = [k for k in ("pose", "joints") if arrivals[k] and ready_at[k](key) == math.inf
                and bag_end - pair[2] > wait_ns]
        if late:
            newest = {"pose": poses, "joints": pans}
            skip("inputs_late", key)
            skipped_at[key] = "inputs_late: " + "; ".join(
                f"no {k if k != 'joints' else 'joint_states pan'} stamped at or after the pair in the bag "
                f"(the newest is {(key - (newest[k].newest_stamp() or key)) * 1e-9:.2f} s older)" for k in late)
            continue
        pose, pan = poses.at(key), pans.at(key)
        if pose is None or pan is None:
            skip("no_pose", key)
            continue
        if setup.motion_limits.check(poses, pans, key) is not None:
            skip("rig_moving", key)
            continue
        try:
            left, right = image_array(pair[0]), image_array(pair[1])
            if left.shape != (cam.height, cam.width, 3) or left.shape != right.shape:
                raise ValueError(f"image size {left.shape[:2]} / {right.shape[:2]} != calibration "
                                 f"{(cam.height, cam.width)}")
        except ValueError:
            skip("bad_image", key)
            continue
        if setup.needs_rectify:
            left, right = setup.calibration.rectify(StereoFrame(left, right, 0, 0, 0))
        yield key, left, right, pose, pan
    if pending:
        skipped["unpaired_image"] += len(pending)


def _first_arrival_at_or_after(samples):
    """``f(stamp)``: earliest receive time (ns) of a sample stamped at or after ``stamp`` (inf: none)."""
    import bisect
    rows = sorted(samples)
    stamps = [t for t, _ in rows]
    suffix_min = [math.inf] * (len(rows) + 1)
    for k in range(len(rows) - 1, -1, -1):
        suffix_min[k] = min(suffix_min[k + 1], rows[k][1])

    def f(stamp):
        return suffix_min[bisect.bisect_left(stamps, stamp)]
    return f
