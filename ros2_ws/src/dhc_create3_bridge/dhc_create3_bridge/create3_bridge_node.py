"""``create3_bridge``: an iRobot Create 3 (or TurtleBot 4) base in place of ``create_driver``.

Towards the stack it keeps create_driver's contract: subscribes ``cmd_vel``
(geometry_msgs/Twist, or TwistStamped with ``enable_stamped_cmd_vel``); publishes ``odom``
(nav_msgs/Odometry), ``hazards`` (dhc_interfaces/CreateHazards), ``battery`` (sensor_msgs/BatteryState) and
``diagnostics``; serves ``resume_safe`` (std_srvs/Trigger). Towards the robot it talks
to the robot's own topics under ``robot_namespace``: publishes its ``cmd_vel``
(Twist), subscribes ``odom``, ``hazard_detection``, ``kidnap_status``, ``dock_status``
and ``battery_state``. Clamping, deadman, the hazard latch, odometry-stall detection and
the stop confirmation are done by :class:`dhc_hardware.create3.base.Create3Base`; this
node only maps topics and parameters to its calls. A runtime set of the speed limits, the
deadman / feedback timeouts, the stop tolerance or the auto-resume parameters is re-applied
to the running base (:meth:`~dhc_hardware.create3.base.Create3Base.reconfigure`); the
others are read-only.
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import BatteryState
from std_srvs.srv import Trigger

from dhc_interfaces.msg import CreateHazards
from dhc_ros_util import RELIABLE, declare_parameters, diagnostics_status, lifecycle_autostart, run_node, sensor_qos
from dhc_ros_util import DIAGNOSTICS_TOPIC, diagnostics_name
from dhc_ros_util.base_driver import BaseDriverNode
from dhc_ros_util.tf import BaseFrames

PARAMETERS = {
    "use_fake_hardware": (False, "true: the robot is the fake world's fake Create 3 (same topics; nothing "
                                 "else changes)"),
    "robot_namespace": ("create3", "namespace of the robot's own topics (cmd_vel, odom, hazard_detection, ...): "
                                   "relative = under this node's namespace (/r1/create3), or absolute "
                                   "(/robot1) as set in the Create 3 webserver"),
    "robot_qos_reliability": ("best_effort", "reliability of the subscriptions to the robot's topics: "
                                             "best_effort (matches reliable and best-effort publishers) "
                                             "or reliable"),
    "robot_qos_depth": (5, "queue depth of the robot topics' QoS [messages]", {"range": (1, 1000)}),
    "robot_cmd_vel_stamped": (False, "false: geometry_msgs/Twist on the robot's cmd_vel; true: "
                                     "geometry_msgs/TwistStamped on its cmd_vel_stamped (firmware I.x)"),
    "deadman_timeout_s": (0.2, "a zero command goes to the robot when no cmd_vel arrived for this long; "
                               "the robot's own timeout (0.5 s) stays as a second line [s]",
                               {"range": (0.02, 5.0), "dynamic": True}),
    "max_speed_mps": (0.3, "forward speed limit, at most the Create 3's 0.306 [m/s]",
                      {"range": (0.01, 0.306), "dynamic": True}),
    "max_wheel_speed_mps": (0.306, "per-wheel speed limit, at most 0.306 (safety_override none) [m/s]",
                            {"range": (0.01, 0.306), "dynamic": True}),
    "feedback_timeout_s": (0.5, "no odom from the robot for this long = 'no feedback': zero command, "
                                "cmd_vel refused (the robot publishes odom at 20 Hz) [s]",
                                {"range": (0.05, 10.0), "dynamic": True}),
    "stop_speed_tolerance": (0.005, "|v| [m/s] and |w| [rad/s] in the robot's odom below which a stop "
                                    "counts as confirmed", {"range": (0.0001, 0.1), "dynamic": True}),
    "auto_resume_safe": (False, "after a hazard stop (cliff, wheel drop, kidnap) drive again by itself once "
                                "the hazard has cleared; off: call resume_safe", {"dynamic": True}),
    "auto_resume_delay_s": (1.0, "with auto_resume_safe: time the hazards must stay clear [s]",
                            {"range": (0.1, 60.0), "dynamic": True}),
    "tick_rate_hz": (50.0, "rate of the deadman / feedback supervision [Hz]", {"range": (1.0, 500.0)}),
    "odom_frame": ("odom", "frame id of odom (REP 105); namespaced robots use a prefix"),
    "base_frame": ("base_link", "child frame id of odom"),
    "frame_prefix": ("", "prefix of odom_frame and base_frame, e.g. 'r1/' (the team launcher sets '<robot>/')"),
    "map_frame": ("map", "world frame id: parent of odom_frame (map -> odom from mocap/pose, on /tf)"),
    "mocap_tf_timeout_s": (1.0, "map -> odom is sent only while the last motion-capture pose is younger "
                                "than this [s]", {"range": (0.01, 60.0)}),
    "enable_stamped_cmd_vel": (False, "false: this node's cmd_vel is geometry_msgs/Twist; true: "
                                      "geometry_msgs/TwistStamped (Nav2's parameter of the same name)"),
    "autostart": (True, "configure and activate at start"),
}


def robot_qos(reliability, depth):
    """QoS of the subscriptions to the robot (its publishers use SensorDataQoS().reliable());
    :func:`dhc_ros_util.sensor_qos`."""
    return sensor_qos(reliability, depth, "robot_qos_reliability")


def yaw_of(q):
    """Yaw (rad) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class Create3BridgeNode(BaseDriverNode):
    """Lifecycle wrapper of :class:`dhc_hardware.create3.base.Create3Base`."""

    def __init__(self):
        super().__init__("create3_bridge")
        self.p = declare_parameters(self, PARAMETERS, apply=self._apply_parameters)
        try:
            from irobot_create_msgs.msg import DockStatus, HazardDetectionVector, KidnapStatus
        except ImportError as exc:
            raise RuntimeError("irobot_create_msgs is not installed: build ros2_ws (its subset) or install "
                               f"ros-jazzy-irobot-create-msgs ({exc})") from None
        self._last_reason = ""
        ns = self.p["robot_namespace"].rstrip("/") or "create3"
        self.robot_ns = ns
        qos = robot_qos(self.p["robot_qos_reliability"], self.p["robot_qos_depth"])
        self.odom_pub = self.create_lifecycle_publisher(Odometry, "odom", RELIABLE)
        self.hazard_pub = self.create_lifecycle_publisher(CreateHazards, "hazards", RELIABLE)
        self.battery_pub = self.create_lifecycle_publisher(BatteryState, "battery", RELIABLE)
        self.diag_pub = self.create_lifecycle_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        cmd_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        if self.p["robot_cmd_vel_stamped"]:
            self.robot_cmd_pub = self.create_publisher(TwistStamped, f"{ns}/cmd_vel_stamped", cmd_qos)
        else:
            self.robot_cmd_pub = self.create_publisher(Twist, f"{ns}/cmd_vel", cmd_qos)
        if self.p["enable_stamped_cmd_vel"]:
            self.create_subscription(TwistStamped, "cmd_vel", lambda m: self._on_cmd_vel(m.twist), RELIABLE)
        else:
            self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, RELIABLE)
        self.frames = BaseFrames(self, self.p["map_frame"], self._frame("odom_frame"), self._frame("base_frame"),
                                 mocap_timeout_s=self.p["mocap_tf_timeout_s"])
        self.create_subscription(Odometry, f"{ns}/odom", self._on_robot_odom, qos)
        self.create_subscription(HazardDetectionVector, f"{ns}/hazard_detection", self._on_robot_hazards, qos)
        self.create_subscription(KidnapStatus, f"{ns}/kidnap_status", self._on_robot_kidnap, qos)
        self.create_subscription(DockStatus, f"{ns}/dock_status", self._on_robot_dock, qos)
        self.create_subscription(BatteryState, f"{ns}/battery_state", self._on_robot_battery, qos)
        self.create_service(Trigger, "resume_safe", self._on_resume_safe)
        lifecycle_autostart(self)

    def _apply_parameters(self, changes):
        """Runtime set of dynamic parameters: re-applied to the running base (configure reads ``self.p``)."""
        base = self.base
        if base is not None:
            base.reconfigure(**changes)         # HardwareConfigError (a ValueError) refuses the set

    # lifecycle ------------------------------------------------------------------------
    def on_configure(self, state):
        from dhc_hardware.create3.base import Create3Base
        from dhc_hardware.errors import HardwareConfigError
        try:
            self.base = Create3Base(
                self._send, deadman_timeout_s=float(self.p["deadman_timeout_s"]),
                max_speed_mps=float(self.p["max_speed_mps"]),
                max_wheel_speed_mps=float(self.p["max_wheel_speed_mps"]),
                feedback_timeout_s=float(self.p["feedback_timeout_s"]),
                stop_speed_tolerance=float(self.p["stop_speed_tolerance"]),
                auto_resume_safe=bool(self.p["auto_resume_safe"]),
                auto_resume_delay_s=float(self.p["auto_resume_delay_s"]))
        except HardwareConfigError as exc:
            self.get_logger().error(f"cannot configure the Create 3 bridge: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(f"Create 3 topics under {self.robot_ns!r} (relative to {self.get_namespace()})")
        return TransitionCallbackReturn.SUCCESS

    def timer_specs(self):
        return [(1.0 / float(self.p["tick_rate_hz"]), self._tick), (0.1, self._publish_hazards),
                (1.0, self._publish_diagnostics)]

    # robot side --------------------------------------------------------------------------
    def _send(self, v, w):
        t = Twist()
        t.linear.x, t.angular.z = float(v), float(w)
        if self.p["robot_cmd_vel_stamped"]:
            ts = TwistStamped()
            ts.header.stamp = self.get_clock().now().to_msg()
            ts.header.frame_id = "base_link"
            ts.twist = t
            t = ts
        self.robot_cmd_pub.publish(t)

    def _on_robot_odom(self, msg):
        base = self.base
        if base is None:
            return
        tw = msg.twist.twist
        base.on_odometry(msg.pose.pose.position.x, msg.pose.pose.position.y, yaw_of(msg.pose.pose.orientation),
                         tw.linear.x, tw.angular.z)
        if not self.active:
            return
        out = Odometry()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self._frame("odom_frame")
        out.child_frame_id = self._frame("base_frame")
        out.pose = msg.pose
        out.twist = msg.twist
        self.odom_pub.publish(out)
        self.frames.publish(out.header.stamp, msg.pose.pose.position.x, msg.pose.pose.position.y,
                            yaw_of(msg.pose.pose.orientation))

    def _on_robot_hazards(self, msg):
        from dhc_hardware.create3.base import Hazard
        if self.base is not None:
            self.base.on_hazards([Hazard(int(d.type), d.header.frame_id) for d in msg.detections])

    def _on_robot_kidnap(self, msg):
        if self.base is not None:
            self.base.on_kidnap(msg.is_kidnapped)

    def _on_robot_dock(self, msg):
        if self.base is not None:
            self.base.on_dock(msg.is_docked)

    def _on_robot_battery(self, msg):
        if self.active:
            self.battery_pub.publish(msg)

    # stack side --------------------------------------------------------------------------
    def _on_cmd_vel(self, msg):
        if not self.active:
            self.get_logger().warning("cmd_vel while the bridge is not active; dropped", throttle_duration_sec=5.0)
            return
        if self.base is None:
            return
        res = self.base.set_velocity(msg.linear.x, msg.angular.z)
        if res.clamped:
            self.get_logger().warning(f"cmd_vel ({msg.linear.x:.3f} m/s, {msg.angular.z:.3f} rad/s) clamped to "
                                      f"({res.v_mps:.3f} m/s, {res.w_radps:.3f} rad/s)", throttle_duration_sec=5.0)
        if not res.sent and res.reason:
            self.get_logger().warning(f"cmd_vel not sent: {res.reason}", throttle_duration_sec=5.0)

    def _on_resume_safe(self, request, response):
        from dhc_hardware.errors import DeviceStateError
        if self.base is None:
            response.success, response.message = False, "bridge not configured"
            return response
        try:
            self.base.resume_safe()
            response.success, response.message = True, "hazard latch cleared; stop sent, confirming"
        except DeviceStateError as exc:
            response.success, response.message = False, str(exc)
        return response

    def _tick(self):
        if self.base is not None:
            self.base.tick()

    def _frame(self, name):
        return f"{self.p['frame_prefix']}{self.p[name]}"

    def _publish_hazards(self):
        if self.base is None or not self.active:
            return
        st = self.base.status()
        h = CreateHazards()
        h.header.stamp = self.get_clock().now().to_msg()
        h.header.frame_id = self._frame("base_frame")
        h.bump_left, h.bump_right = st.bumps
        h.wheel_drop_left, h.wheel_drop_right = st.wheel_drops
        h.cliff_left, h.cliff_front_left, h.cliff_front_right, h.cliff_right = st.cliffs
        # no OI on a Create 3: SAFE while it drives, PASSIVE while a hazard holds it, OFF unknown
        h.oi_mode = {"ok": CreateHazards.OI_MODE_SAFE, "hazard": CreateHazards.OI_MODE_PASSIVE,
                     "confirming stop": CreateHazards.OI_MODE_SAFE}.get(st.state, CreateHazards.OI_MODE_OFF)
        h.stop_reason = st.stop_reason
        if h.stop_reason and h.stop_reason != self._last_reason:
            if st.state in ("hazard", "no feedback"):
                self.get_logger().error(f"Create 3 stopped: {h.stop_reason}")
            else:                              # connecting, confirming stop: expected on the way up
                self.get_logger().info(f"Create 3 held: {h.stop_reason}")
        elif self._last_reason and not h.stop_reason:
            self.get_logger().info("Create 3 driving again (stop confirmed)")
        self._last_reason = h.stop_reason
        self.hazard_pub.publish(h)

    def _publish_diagnostics(self):
        if self.base is None or not self.active:
            return
        st = self.base.status()
        level = {"ok": DiagnosticStatus.OK, "hazard": DiagnosticStatus.WARN,
                 "confirming stop": DiagnosticStatus.OK}.get(st.state, DiagnosticStatus.ERROR)
        values = {k: getattr(st, k) for k in ("state", "stop_reason", "active_hazards", "kidnapped", "docked",
                                                "odom_age_s", "hazard_age_s", "odom_messages", "hazard_messages",
                                                "feedback_losses", "stop_sequences", "last_stop_confirm_s",
                                                "commands_clamped", "commands_rejected", "deadman_stops",
                                                "hazard_stops", "auto_resumes", "command")}
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [diagnostics_status(diagnostics_name(self, "iRobot Create 3"), self.robot_ns, level,
                                         st.state, values)]
        self.diag_pub.publish(arr)


def main(args=None):
    return run_node(Create3BridgeNode, args)
