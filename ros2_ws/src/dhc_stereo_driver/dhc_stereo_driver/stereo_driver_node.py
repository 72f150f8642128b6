"""``stereo_driver``: synchronized stereo pairs as sensor_msgs/Image + CameraInfo.

Publishes ``stereo/left/image_raw``, ``stereo/right/image_raw`` (bgr8, same stamp) and
``stereo/left/camera_info``, ``stereo/right/camera_info``; serves ``stereo/capture``
(std_srvs/Trigger: grab one pair now and publish it — the navigator calls it at each
observation waypoint) and optionally streams at ``rate_hz``.

Backends (selected by :func:`dhc_hardware.factory.open_stereo_capture`):
``genicam`` (Flea3 through a GenTL producer), ``opencv`` (UVC), and with
``use_fake_hardware`` the synthetic renderer, which renders the fake world's balls
(``/fake_world/landmarks``) from the TRUE rig pose (``fake/base_truth`` +
``fake/pan_truth``), so the images carry the errors a real robot would see. A fake pair
shows the world as it was at its image stamp, like a real exposure: the capture waits
(at most ``truth_wait_s``) until the fake world's truth stamped at or after that instant
has arrived and renders from the truth interpolated there, however late the messages
come on a loaded machine. The truth is received by a hidden helper node on a thread of its
own (:mod:`dhc_stereo_driver.truth_listener`), so the driver runs on a single-threaded
executor, alone or composed with a robot's other nodes.

Frames (``frame_prefix`` + name; the team launcher sets the prefix ``<robot>/``): the left
image and camera_info are in ``left_frame``, the right ones in ``right_frame``, the two
cameras' own optical frames, ``baseline`` apart as the right camera's ``P[0, 3] =
-fx * baseline`` says. Both hang off ``pan_frame`` by fixed transforms (from the mount
parameters and the calibration that camera_info carries), sent once on ``/tf_static``;
``base_frame -> pan_frame`` (the pan angle of each ``joint_states`` message, at its
stamp) goes on ``/tf`` (see :mod:`dhc_hardware.vision.rig`).
"""
import bisect
import collections
import time
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from dhc_interfaces.msg import LandmarkEstimateArray
from dhc_ros_util import IMAGES, LATCHED, RELIABLE, declare_parameters, diagnostics_status, run_node
from dhc_ros_util import DIAGNOSTICS_TOPIC, diagnostics_name
from dhc_ros_util.tf import TF_QOS, TF_STATIC_QOS, TF_STATIC_TOPIC, TF_TOPIC, frame_id, transform_stamped

PARAMETERS = {
    "use_fake_hardware": (False, "true: render synthetic images of the fake world"),
    "backend": ("genicam", "real backend: genicam (Flea3 via GenTL) or opencv (UVC)"),
    "cti_path": ("", "GenTL producer (.cti) of the cameras, e.g. FLIR Spinnaker's"),
    "left_serial": ("", "serial number of the left camera (genicam)"),
    "right_serial": ("", "serial number of the right camera (genicam)"),
    "left_device": ("/dev/video0", "left device (opencv)"),
    "right_device": ("/dev/video1", "right device (opencv)"),
    "downsample": (24, "integer downsampling of the native images (paper: 24, 1280x1024 -> 54x43)",
                   {"range": (1, 256)}),
    "calibration_dir": ("", "directory with left.yaml/right.yaml ROS camera_info files (native resolution)"),
    "ideal_width": (1280, "native width of the ideal camera when no calibration is given [px]",
                    {"range": (8, 20000)}),
    "ideal_height": (1024, "native height of the ideal camera [px]", {"range": (8, 20000)}),
    "ideal_fov_deg": (60.0, "horizontal field of view of the ideal camera [deg]", {"range": (1.0, 179.0)}),
    "ideal_baseline_m": (0.12, "baseline of the ideal camera [m]", {"range": (0.001, 10.0)}),
    "mount_height_m": (0.30, "height of the rig above the floor [m]", {"range": (0.0, 10.0)}),
    "mount_forward_m": (0.0, "pan axis ahead of the robot centre [m]", {"range": (-5.0, 5.0)}),
    "mount_tilt_rad": (0.0, "fixed downward pitch of the optical axis [rad]",
                       {"range": (-1.5707963267948966, 1.5707963267948966)}),
    "render_noise_sigma": (1.5, "synthetic sensor noise, standard deviation [grey levels]", {"range": (0.0, 255.0)}),
    "render_supersample": (8, "synthetic anti-aliasing supersampling factor", {"range": (1, 64)}),
    "seed": (0, "seed of the synthetic sensor noise", {"range": (0, 2147483647)}),
    "timeout_s": (1.0, "frame timeout [s]", {"range": (0.01, 60.0)}),
    "truth_wait_s": (1.0, "fake hardware: wait at most this long for the world's truth at the image stamp [s]",
                     {"range": (0.0, 60.0)}),
    "rate_hz": (0.0, "continuous capture rate [Hz]; 0 = only on stereo/capture", {"range": (0.0, 200.0)}),
    "frame_prefix": ("", "prefix of every frame id below, e.g. 'r1/' (the team launcher sets '<robot>/')"),
    "base_frame": ("base_link", "robot body frame, parent of pan_frame"),
    "pan_frame": ("pan_link", "frame turning with the pan servo (origin at the pan/tilt pivot)"),
    "left_frame": ("stereo_left_optical_frame", "optical frame of the left camera: its images and camera_info"),
    "right_frame": ("stereo_right_optical_frame", "optical frame of the right camera: its images and camera_info"),
    "pan_joint": ("pan_joint", "name of the pan joint in joint_states (base_frame -> pan_frame on /tf)"),
}


class StereoDriver(Node):
    """Wraps a :class:`dhc_hardware.camera.StereoCapture` backend (see module docstring)."""

    def __init__(self):
        super().__init__("stereo_driver")
        self.p = declare_parameters(self, PARAMETERS)
        from dhc_hardware.factory import stereo_calibration
        self.calibration = stereo_calibration(self.p)
        left_info, right_info = self.calibration.to_camera_info_dicts()
        self.frame_ids = {k: frame_id(self.p["frame_prefix"], self.p[f"{k}_frame"])
                          for k in ("base", "pan", "left", "right")}
        self.infos = (self._info_msg(left_info, self.frame_ids["left"]),
                      self._info_msg(right_info, self.frame_ids["right"]))
        self.lock = threading.Lock()
        self.capture = None
        self.frames = 0
        self.failures = 0
        self._truth = {"base": collections.deque(maxlen=500), "pan": collections.deque(maxlen=500)}
        self._truth_lock = threading.Lock()
        self._capture_ns = None
        self.pubs = (self.create_publisher(Image, "stereo/left/image_raw", IMAGES),
                     self.create_publisher(Image, "stereo/right/image_raw", IMAGES),
                     self.create_publisher(CameraInfo, "stereo/left/camera_info", IMAGES),
                     self.create_publisher(CameraInfo, "stereo/right/camera_info", IMAGES))
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        self._start_tf()
        self.truth = None
        if self.p["use_fake_hardware"]:
            from dhc_stereo_driver.truth_listener import TruthListener
            self.truth = TruthListener(self, [(PoseStamped, "fake/base_truth", self._on_base_truth, RELIABLE),
                                              (JointState, "fake/pan_truth", self._on_pan_truth, RELIABLE),
                                              (LandmarkEstimateArray, "/fake_world/landmarks", self._on_world,
                                               LATCHED)])
        else:
            self._open_real()
        self.create_service(Trigger, "stereo/capture", self._on_capture,
                            callback_group=MutuallyExclusiveCallbackGroup())
        if self.p["rate_hz"] > 0:
            self.create_timer(1.0 / self.p["rate_hz"], self._stream, callback_group=MutuallyExclusiveCallbackGroup())
        self.create_timer(1.0, self._publish_diagnostics)

    def destroy_node(self):
        if self.truth is not None:
            self.truth.destroy()
            self.truth = None
        return super().destroy_node()

    # frames ------------------------------------------------------------------------------------
    def _mount(self):
        from dhc_hardware.vision.rig import RigMount
        return RigMount(height=self.p["mount_height_m"], forward_offset=self.p["mount_forward_m"],
                        tilt=self.p["mount_tilt_rad"])

    def _start_tf(self):
        """Static ``pan_frame -> left/right optical frames`` (from the calibration published in
        camera_info and the mount) on /tf_static; ``base_frame -> pan_frame`` on /tf per joint state."""
        from rclpy.qos import qos_profile_sensor_data
        from tf2_msgs.msg import TFMessage

        from dhc_hardware.vision.rig import optical_frame_transforms
        cal = self.calibration
        (r_l, t_l), (r_r, t_r) = optical_frame_transforms(self._mount(), cal.baseline, cal.R1, cal.R2)
        stamp = self.get_clock().now().to_msg()
        f = self.frame_ids
        self.static_tf = TFMessage(transforms=[
            transform_stamped(f["pan"], f["left"], stamp, rotation=r_l, translation=t_l),
            transform_stamped(f["pan"], f["right"], stamp, rotation=r_r, translation=t_r)])
        self.static_tf_pub = self.create_publisher(TFMessage, TF_STATIC_TOPIC, TF_STATIC_QOS)
        self.static_tf_pub.publish(self.static_tf)
        self.tf_pub = self.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        self._tf_type = TFMessage
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data)

    def _on_joint_states(self, msg):
        from dhc_hardware.errors import HardwareConfigError
        from dhc_hardware.vision.rig import pan_link_transform
        try:
            pan = msg.position[list(msg.name).index(self.p["pan_joint"])]
            rot, trans = pan_link_transform(pan, self._mount())
        except (ValueError, IndexError, HardwareConfigError) as exc:
            self.get_logger().warning(f"joint_states without a usable {self.p['pan_joint']!r} position "
                                      f"({exc}); no {self.frame_ids['pan']} transform", throttle_duration_sec=5.0)
            return
        self.tf_pub.publish(self._tf_type(transforms=[
            transform_stamped(self.frame_ids["base"], self.frame_ids["pan"], msg.header.stamp,
                              rotation=rot, translation=trans)]))

    # backends ------------------------------------------------------------------------------
    def _open_real(self):
        from dhc_hardware.errors import CameraError, HardwareConfigError
        from dhc_hardware.factory import open_stereo_capture
        try:
            self.capture = open_stereo_capture(self.p)
            self.capture.open()
        except (CameraError, HardwareConfigError) as exc:
            self.get_logger().error(f"camera backend {self.p['backend']!r} unavailable: {exc}")
            self.capture = None

    def _on_world(self, msg):
        from dhc_hardware.factory import open_stereo_capture
        balls = [(e.landmark_id, e.color, (e.position.x, e.position.y, e.position.z)) for e in msg.estimates]
        with self.lock:
            if self.capture is not None:
                return
            self.capture = open_stereo_capture(self.p, balls=balls, pose_source=self._truth_rig_pose,
                                               calibration=self.calibration)
            self.capture.open()
        self.get_logger().info(f"synthetic cameras ready: {len(balls)} balls in the fake world")

    def _on_base_truth(self, msg):
        q = msg.pose.orientation
        yaw = float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))
        self._add_truth("base", msg.header.stamp, (msg.pose.position.x, msg.pose.position.y, yaw))

    def _on_pan_truth(self, msg):
        if msg.position:
            self._add_truth("pan", msg.header.stamp, (float(msg.position[0]),))

    def _add_truth(self, kind, stamp, value):
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        with self._truth_lock:
            hist = self._truth[kind]
            if not hist or ns > hist[-1][0]:
                hist.append((ns, value))

    def _truth_at(self, kind, ns):
        """Truth of ``kind`` linearly interpolated at ``ns`` (angles unwrapped), or None."""
        with self._truth_lock:
            hist = list(self._truth[kind])
        stamps = [h[0] for h in hist]
        k = bisect.bisect_left(stamps, ns)
        if k >= len(hist):
            return None                       # not arrived yet
        if k == 0 or stamps[k] == ns:
            return hist[k][1]
        (t0, a), (t1, b) = hist[k - 1], hist[k]
        w = (ns - t0) / (t1 - t0)
        out = []
        for i, (u, v) in enumerate(zip(a, b)):
            if (kind == "base" and i == 2) or kind == "pan":
                v = u + float(np.arctan2(np.sin(v - u), np.cos(v - u)))
            out.append(u + w * (v - u))
        return tuple(out)

    def _truth_rig_pose(self):
        """The true rig pose at the stamp of the pair being captured (fake hardware)."""
        from dhc_hardware.vision.rig import RigPose
        ns = self._capture_ns
        deadline = time.monotonic() + self.p["truth_wait_s"]
        while True:
            base, pan = self._truth_at("base", ns), self._truth_at("pan", ns)
            if base is not None and pan is not None:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"no ground truth of the fake world at the image stamp within "
                                   f"{self.p['truth_wait_s']} s")
            time.sleep(0.005)
        x, y, yaw = base
        return RigPose.from_robot(x, y, yaw, pan[0], self._mount())

    # capture ---------------------------------------------------------------------------------
    def _grab_and_publish(self):
        from dhc_hardware.errors import CameraError
        with self.lock:
            cap = self.capture
        if cap is None:
            return False, "waiting: camera not ready"
        if self.pubs[0].get_subscription_count() == 0 or self.pubs[1].get_subscription_count() == 0:
            return False, "waiting: no subscriber for the images yet"
        now = self.get_clock().now()
        self._capture_ns = now.nanoseconds          # the exposure instant (fake: render the truth here)
        try:
            frame = cap.grab(timeout_s=self.p["timeout_s"])
        except CameraError as exc:
            self.failures += 1
            self.get_logger().warning(f"capture failed: {exc}", throttle_duration_sec=2.0)
            return False, str(exc)
        stamp = now.to_msg() if self.p["use_fake_hardware"] else self.get_clock().now().to_msg()
        for pub, img, frame_name in ((self.pubs[0], frame.left, self.frame_ids["left"]),
                                     (self.pubs[1], frame.right, self.frame_ids["right"])):
            pub.publish(self._image_msg(img, stamp, frame_name))
        for pub, info in ((self.pubs[2], self.infos[0]), (self.pubs[3], self.infos[1])):
            info.header.stamp = stamp
            pub.publish(info)
        self.frames += 1
        return True, f"pair {frame.sequence} published"

    def _on_capture(self, request, response):
        response.success, response.message = self._grab_and_publish()
        return response

    def _stream(self):
        self._grab_and_publish()

    def _image_msg(self, img, stamp, frame_name):
        m = Image()
        m.header.stamp = stamp
        m.header.frame_id = frame_name
        arr = np.ascontiguousarray(img)
        m.height, m.width = int(arr.shape[0]), int(arr.shape[1])
        if arr.ndim == 2:
            m.encoding, m.step = "mono8", m.width
        else:
            m.encoding, m.step = "bgr8", m.width * 3
        m.data = arr.tobytes()
        return m

    def _info_msg(self, d, frame_name):
        m = CameraInfo()
        m.header.frame_id = frame_name
        m.height, m.width = int(d["height"]), int(d["width"])
        m.distortion_model = d["distortion_model"]
        m.d, m.k, m.r, m.p = list(d["d"]), list(d["k"]), list(d["r"]), list(d["p"])
        m.binning_x, m.binning_y = int(d["binning_x"]), int(d["binning_y"])
        return m

    def _publish_diagnostics(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        level = DiagnosticStatus.OK if self.capture is not None else DiagnosticStatus.ERROR
        arr.status = [diagnostics_status(diagnostics_name(self, "stereo cameras"),
                                         "synthetic" if self.p["use_fake_hardware"] else self.p["backend"],
                                         level, "ok" if level == DiagnosticStatus.OK else "no camera",
                                         {"frames": self.frames, "failures": self.failures})]
        self.diag_pub.publish(arr)

    def on_process_exit(self):
        with self.lock:
            if self.capture is not None:
                self.capture.close()


def main(args=None):
    return run_node(StereoDriver, args, threads=1)
