"""``triangulation_kf``: stereo pairs -> landmark observations -> one Kalman filter per landmark.

For every synchronized pair on ``stereo/{left,right}/image_raw`` (same stamp): ball
detection per colour, bias correction (Appendix A, ``bias_file``), triangulation
(eq. 19) and ``Q = T J P J^T T^T`` in the world frame from the rig pose at capture
time (``mocap/pose`` + the pan angle of ``joint_states``), then a full 3-D Kalman
update (eq. 1c) of that landmark's filter, initialized from the bundle's prior.
Publishes every accepted ``landmarks/observations`` (dhc_interfaces/StereoObservation)
and ``landmarks/estimates`` (LandmarkEstimateArray) after each update and at 1 Hz. A ball
that was seen but not measured (cut by the image border, partly occluded, in one camera
only) is published on ``landmarks/sightings`` (LandmarkSighting: roughly where it is), so
that the navigator can re-aim the rig at it. Every pair received (and every image whose
other half never came) gets one ``landmarks/pair_decisions`` record (PairDecision: its
outcome and the landmarks fused), so that a replay can honour the decisions that depended
on arrival times.
Rejected measurements (NaN, disparity, outside the image or the calibration, beyond
``max_range_m``, innovation outside the gate, unknown colour) are logged with the
reason and counted; they never reach the filter.

A pair is decided only from inputs stamped at or before the image, and only once they
have all arrived (like a tf2 message filter): it waits until a motion-capture pose and a
pan angle stamped at or after the image stamp are in, so that the rig-moving check sees
the whole window and a replay of the same inputs makes the same decisions. A pair whose
inputs are still missing after ``input_wait_s`` is rejected (``inputs_late``). The pan
angle is the ``pan_joint`` entry of ``joint_states``, by name.
"""
import collections
import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState

from dhc_interfaces.msg import LandmarkEstimate, LandmarkEstimateArray, LandmarkSighting, PairDecision, StereoObservation
from dhc_ros_util import RELIABLE, SENSOR_BUFFERED, PoseFrameFilter, declare_parameters, run_node, sensor_qos
from dhc_triangulation.estimator import (Rejected, StampedHistory, build_estimator, image_to_array,
                                         pan_from_joint_state, stamp_ns, yaw_of)

PARAMETERS = {
    "robot_id": ("r1", "this robot's name (recorded as the observer)"),
    "bundle_path": ("", "policy bundle: landmark ids, colours and priors"),
    "bias_file": ("", "bias-correction calibration (dhc-fit-bias output); empty = no correction, P = pixel_covariance"),
    "pixel_covariance": ("P_r1", "pixel covariance without a bias file: P_r1 or P_r2 of Appendix A"),
    "calibration_dir": ("", "camera_info directory (as stereo_driver); empty = ideal camera below"),
    "ideal_width": (1280, "native width of the ideal camera [px]", {"range": (8, 20000)}),
    "ideal_height": (1024, "native height of the ideal camera [px]", {"range": (8, 20000)}),
    "ideal_fov_deg": (60.0, "horizontal field of view of the ideal camera [deg]", {"range": (1.0, 179.0)}),
    "ideal_baseline_m": (0.12, "baseline of the ideal camera [m]", {"range": (0.001, 10.0)}),
    "downsample": (24, "downsampling of the images (as stereo_driver)", {"range": (1, 256)}),
    "mount_height_m": (0.30, "height of the rig above the floor [m]", {"range": (0.0, 10.0)}),
    "mount_forward_m": (0.0, "pan axis ahead of the robot centre [m]", {"range": (-5.0, 5.0)}),
    "mount_tilt_rad": (0.0, "fixed downward pitch of the optical axis [rad]",
                       {"range": (-1.5707963267948966, 1.5707963267948966)}),
    "max_range_m": (1.0, "reject observations farther than this from the rig [m]", {"range": (0.01, 100.0)}),
    "innovation_gate_probability": (0.9999, "chi-square gate on the innovation (3 dof); 1 disables",
                                    {"range": (0.5, 1.0)}),
    "min_disparity_px": (0.5, "smallest accepted disparity [px]", {"range": (0.0, 1000.0)}),
    "pixel_sigma_floor_px": (0.2, "added to the fitted pixel standard deviations (unmodelled residual bias, e.g. colour-dependent shading) [px]",
                             {"range": (0.0, 100.0)}),
    "rig_position_sigma_m": (0.002, "rig position uncertainty added to Q (motion capture) [m]",
                             {"range": (0.0, 1.0)}),
    "rig_yaw_sigma_rad": (0.003, "rig heading uncertainty added to Q (motion capture + pan servo) [rad]",
                          {"range": (0.0, 1.0)}),
    "rig_tilt_sigma_rad": (0.003, "rig pitch uncertainty added to Q (mount calibration) [rad]",
                           {"range": (0.0, 1.0)}),
    "rig_still_window_s": (0.15, "reject a pair if the rig moved during this long before its stamp; 0 disables [s]",
                           {"range": (0.0, 10.0)}),
    "rig_still_max_position_m": (0.01, "largest motion-capture position change allowed in the window [m]",
                                 {"range": (0.0, 10.0)}),
    "rig_still_max_yaw_rad": (0.02, "largest motion-capture yaw change allowed in the window [rad]",
                              {"range": (0.0, 3.141592653589793)}),
    "rig_still_max_pan_rad": (0.01, "largest pan-angle change allowed in the window [rad]",
                              {"range": (0.0, 3.141592653589793)}),
    "map_frame": ("map", "world frame id"),
    # a literal (dhc-replay reads this table from the source): dhc_ros_util.DEFAULT_MOCAP_FRAME_IDS
    "mocap_frame_ids": (["map", "world"], "frame ids of mocap/pose taken as the map frame (vrpn_mocap stamps 'world'); poses in any other frame are dropped with a rate-limited warning"),
    "image_reliability": ("reliable", "QoS reliability of the image subscriptions: reliable (our stereo_driver; no frame "
                          "of a pair is lost) or best_effort (matches best-effort camera drivers too)"),
    "pan_joint": ("pan_joint", "name of the pan joint in joint_states"),
    "input_wait_s": (1.0, "wait at most this long for the pose and pan angle at an image's stamp [s]",
                     {"range": (0.0, 60.0), "dynamic": True}),
}


class TriangulationKf(Node):
    """Maps topics and parameters onto :class:`dhc_triangulation.estimator.LandmarkEstimator`."""

    def __init__(self):
        super().__init__("triangulation_kf")
        self.p = declare_parameters(self, PARAMETERS)
        from planner_core.bundle import load_bundle
        setup = build_estimator(self.p, load_bundle(self.p["bundle_path"]).landmarks)
        if not self.p["bias_file"]:
            self.get_logger().warning("no bias_file: raw pixels are not bias-corrected")
        self.estimator, self.calibration, self.camera = setup.estimator, setup.calibration, setup.camera
        self.motion_limits = setup.motion_limits
        self.needs_rectify = setup.needs_rectify
        self.poses = StampedHistory()          # mocap (x, y, yaw) by stamp
        self.pans = StampedHistory()           # pan angle by stamp
        self.pending = {}
        self.waiting = collections.deque()     # complete pairs waiting for their pose / pan
        self._rejection_log = {}
        self.latencies = collections.deque(maxlen=1000)
        self.obs_pub = self.create_publisher(StereoObservation, "landmarks/observations", RELIABLE)
        self.est_pub = self.create_publisher(LandmarkEstimateArray, "landmarks/estimates", RELIABLE)
        self.sighting_pub = self.create_publisher(LandmarkSighting, "landmarks/sightings", RELIABLE)
        self.decision_pub = self.create_publisher(PairDecision, "landmarks/pair_decisions", RELIABLE)
        self._decisions = 0                    # sequence number of the next PairDecision
        self.pose_frames = PoseFrameFilter(self.get_logger(), self.p["mocap_frame_ids"])
        images = sensor_qos(self.p["image_reliability"], 5, "image_reliability")
        self.create_subscription(PoseStamped, "mocap/pose", self._on_pose, SENSOR_BUFFERED)
        self.create_subscription(JointState, "joint_states", self._on_joints, SENSOR_BUFFERED)
        self.create_subscription(Image, "stereo/left/image_raw", lambda m: self._on_image(0, m), images)
        self.create_subscription(Image, "stereo/right/image_raw", lambda m: self._on_image(1, m), images)
        self.create_timer(1.0, self._publish_estimates)
        # a pair is processed as soon as its pose and pan arrive (_drain runs on every pose,
        # pan angle and image); this timer only ends the wait of a pair whose inputs never
        # come (inputs_late), so a quarter of input_wait_s is fine enough (was a 20 Hz poll)
        self.create_timer(min(0.5, max(0.05, float(self.p["input_wait_s"]) / 4.0)), self._drain)

    def _on_pose(self, msg):
        if not self.pose_frames.accept(msg):
            return
        self.poses.add(stamp_ns(msg.header), (msg.pose.position.x, msg.pose.position.y,
                                               yaw_of(msg.pose.orientation)))
        self._drain()

    def _on_joints(self, msg):
        pan = pan_from_joint_state(msg.name, msg.position, self.p["pan_joint"])
        if pan is not None:
            self.pans.add(stamp_ns(msg.header), pan)
            self._drain()

    def _drain(self):
        """Process the waiting pairs whose pose and pan at the image stamp have arrived."""
        while self.waiting:
            left, right, t_received = self.waiting[0]
            stamp = stamp_ns(left.header)
            newest = (self.poses.newest_stamp(), self.pans.newest_stamp())
            ready = all(t is not None and t >= stamp for t in newest)
            if not ready and time.monotonic() - t_received < self.p["input_wait_s"]:
                return
            self.waiting.popleft()
            if not ready:
                self._log_rejection(Rejected("inputs_late", f"no pose / pan angle stamped at or after the "
                                                           f"image within {self.p['input_wait_s']} s"))
                self._decide(left.header.stamp, PairDecision.OUTCOME_INPUTS_LATE, t_received)
                continue
            self._process(left, right, t_received)

    def _on_image(self, side, msg):
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        pair = self.pending.setdefault(key, [None, None, time.monotonic()])
        pair[side] = msg
        if pair[0] is not None and pair[1] is not None:
            del self.pending[key]
            self.waiting.append((pair[0], pair[1], pair[2]))
            self._drain()
        for k in [k for k, v in self.pending.items() if time.monotonic() - v[2] > 5.0]:
            half = self.pending.pop(k)    # half pairs never completed
            self._log_rejection(Rejected("unpaired_image", "no image of the other camera within 5 s"))
            self._decide((half[0] if half[0] is not None else half[1]).header.stamp, PairDecision.OUTCOME_UNPAIRED_IMAGE, half[2])

    def _decide(self, stamp, outcome, t_received, fused=()):
        """Publish this pair's PairDecision (``stamp``: the images' builtin_interfaces/Time)."""
        m = PairDecision(robot_id=self.p["robot_id"], sequence=self._decisions, outcome=outcome,
                         fused_landmark_ids=[int(f.landmark_id) for f in fused],
                         wait_s=float(time.monotonic() - t_received))
        m.header.stamp, m.header.frame_id = stamp, self.p["map_frame"]
        self._decisions = (self._decisions + 1) % 2 ** 32
        self.decision_pub.publish(m)

    def _log_rejection(self, r):
        """Log every rejection reason at most once per second, with the count suppressed since."""
        now = time.monotonic()
        last, suppressed = self._rejection_log.get(r.reason, (-math.inf, 0))
        if now - last < 1.0:
            self._rejection_log[r.reason] = (last, suppressed + 1)
            return
        more = f" (+{suppressed} more since the last report)" if suppressed else ""
        self.get_logger().warning(f"measurement rejected ({r.reason}){' ' + str(r.color) if r.color else ''}: "
                                  f"{r.detail}{more}")
        self._rejection_log[r.reason] = (now, 0)

    def _process(self, left_msg, right_msg, t_received):
        stamp = stamp_ns(left_msg.header)
        pose, pan = self.poses.at(stamp), self.pans.at(stamp)
        if pose is None or pan is None:
            self._log_rejection(Rejected("no_pose", "no mocap pose / pan angle at the image stamp"))
            self._decide(left_msg.header.stamp, PairDecision.OUTCOME_NO_POSE, t_received)
            return
        moving = self.motion_limits.check(self.poses, self.pans, stamp)
        if moving is not None:
            self._log_rejection(moving)
            self._decide(left_msg.header.stamp, PairDecision.OUTCOME_RIG_MOVING, t_received)
            return
        try:
            left, right = image_to_array(left_msg), image_to_array(right_msg)
            if left.shape != (self.camera.height, self.camera.width, 3) or left.shape != right.shape:
                raise ValueError(f"image size {left.shape[:2]} / {right.shape[:2]} != calibration "
                                 f"{(self.camera.height, self.camera.width)}")
        except ValueError as exc:
            self._log_rejection(Rejected("bad_image", str(exc)))
            self._decide(left_msg.header.stamp, PairDecision.OUTCOME_BAD_IMAGE, t_received)
            return
        if self.needs_rectify:
            from dhc_hardware.camera.base import StereoFrame
            left, right = self.calibration.rectify(StereoFrame(left, right, 0, 0, 0))
        result = self.estimator.process_pair(left, right, pose, pan, stamp)
        self._decide(left_msg.header.stamp, PairDecision.OUTCOME_PROCESSED, t_received, result.fused)
        for r in result.rejected:
            self._log_rejection(r)
        for f in result.fused:
            self.obs_pub.publish(observation_msg(f, self.p["robot_id"], left_msg.header.stamp, self.p["map_frame"]))
        for s in result.sightings:
            m = LandmarkSighting(robot_id=self.p["robot_id"], landmark_id=int(s.landmark_id), color=s.color,
                                 reason=s.reason)
            m.header.stamp, m.header.frame_id = left_msg.header.stamp, self.p["map_frame"]
            m.point.x, m.point.y, m.point.z = (float(v) for v in s.point)
            self.sighting_pub.publish(m)
        if result.fused:
            self._publish_estimates()
            self.latencies.append(time.monotonic() - t_received)

    def _publish_estimates(self):
        self.est_pub.publish(estimates_msg(self.estimator, self.get_clock().now().to_msg(), self.p["map_frame"]))


def observation_msg(f, robot_id, stamp, frame_id):
    """dhc_interfaces/StereoObservation of a :class:`Fused` measurement."""
    m = StereoObservation()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.robot_id = robot_id
    m.landmark_id = int(f.landmark_id)
    m.color = f.color
    m.raw_pixels = [float(v) for v in f.raw_pixels]
    m.corrected_pixels = [float(v) for v in f.corrected_pixels]
    m.point.x, m.point.y, m.point.z = (float(v) for v in f.point)
    m.covariance = [float(v) for v in f.covariance.ravel()]
    m.rig_pose.position.x, m.rig_pose.position.y, m.rig_pose.position.z = (float(v) for v in f.rig_translation)
    (m.rig_pose.orientation.x, m.rig_pose.orientation.y,
     m.rig_pose.orientation.z, m.rig_pose.orientation.w) = _quaternion(f.rig_rotation)
    return m


def estimates_msg(estimator, stamp, frame_id):
    """dhc_interfaces/LandmarkEstimateArray of every filter of ``estimator``."""
    msg = LandmarkEstimateArray()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.robot_id = estimator.robot_id
    for lid, color, mean, cov, n, observers in estimator.estimates():
        e = LandmarkEstimate()
        e.landmark_id = lid
        e.color = color
        e.position.x, e.position.y, e.position.z = (float(v) for v in mean)
        e.covariance = [float(v) for v in cov.ravel()]
        e.n_observations = int(n)
        e.observers = observers
        msg.estimates.append(e)
    return msg


def _quaternion(r):
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (r[j, i] + r[i, j]) / s
    q[k] = (r[k, i] + r[i, k]) / s
    q[3] = (r[k, j] - r[j, k]) / s
    return tuple(float(v) for v in q)


def main(args=None):
    return run_node(TriangulationKf, args, threads=1)
