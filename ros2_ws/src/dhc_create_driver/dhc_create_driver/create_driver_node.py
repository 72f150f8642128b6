"""``create_driver``: iRobot Create base as a lifecycle node (Safe mode only, never Full).

Subscribes ``cmd_vel`` (geometry_msgs/Twist: linear.x m/s, angular.z rad/s; or
geometry_msgs/TwistStamped with ``enable_stamped_cmd_vel``, as Nav2 on Jazzy sends); publishes
``odom`` (nav_msgs/Odometry), ``hazards`` (dhc_interfaces/CreateHazards: bumps, wheel
drops, cliffs, OI mode, stop reason), ``battery`` (sensor_msgs/BatteryState) and
``diagnostics``; serves ``resume_safe`` (std_srvs/Trigger) to leave Passive after a
wheel drop / cliff. The deadman (wheels stop when cmd_vel goes silent), clamping,
Passive detection and reconnection are done by :class:`dhc_hardware.create.CreateDriver`;
this node only maps topics and parameters to its calls. A runtime set of the speed limits,
the deadman timeout or the auto-resume parameters is re-applied to the running driver
(:meth:`~dhc_hardware.create.driver.CreateDriver.reconfigure`); the others are read-only.
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import BatteryState
from std_srvs.srv import Trigger

from dhc_interfaces.msg import CreateHazards
from dhc_ros_util import RELIABLE, declare_parameters, diagnostics_status, lifecycle_autostart, run_node
from dhc_ros_util import DIAGNOSTICS_TOPIC, diagnostics_name
from dhc_ros_util.base_driver import BaseDriverNode
from dhc_ros_util.tf import BaseFrames

PARAMETERS = {
    "use_fake_hardware": (False, "true: 'port' is the fake world's simulated Create pty link"),
    "port": ("/dev/dhc_create", "serial device of the Create (USB cable / FTDI); /dev/dhc_create is the "
                                "link made by the shipped udev rules (udev/99-dhc-serial.rules)"),
    "model": ("create2", "robot model: create2 (115200 baud, encoder odometry) or create1 (57600 baud)"),
    "baud": (0, "serial baud rate [bit/s]; 0 = the model's default", {"range": (0, 1000000)}),
    "deadman_timeout_s": (0.2, "wheels stop when no cmd_vel arrived for this long [s]",
                          {"range": (0.02, 5.0), "dynamic": True}),
    "max_speed_mps": (0.3, "forward speed limit [m/s]", {"range": (0.01, 0.5), "dynamic": True}),
    "max_wheel_speed_mm_s": (500, "per-wheel speed limit [mm/s] (OI maximum 500)",
                             {"range": (1, 500), "dynamic": True}),
    "reconnect_period_s": (0.5, "retry period after the port disappeared [s]", {"range": (0.05, 60.0)}),
    "feedback_timeout_s": (0.25, "no sensor frame for this long = 'no feedback' [s]", {"range": (0.02, 10.0)}),
    "auto_resume_safe": (False, "after a Passive fall-back (cliff, wheel drop) return to Safe by itself once "
                                "the hazard has cleared; off: call resume_safe (a Create 2 left in Passive "
                                "sleeps after 5 minutes)", {"dynamic": True}),
    "auto_resume_delay_s": (1.0, "with auto_resume_safe: time the hazards must stay clear [s]",
                            {"range": (0.1, 60.0), "dynamic": True}),
    "angle_read_period_s": (1.0, "create1 only: read the angle packet once per this period (each read "
                                 "drops the fraction of a degree) and predict the heading in between from "
                                 "the requested wheel speeds; 0 = angle in every 15 ms frame [s]",
                                 {"range": (0.0, 60.0)}),
    "odom_rate_hz": (20.0, "odom (and odom -> base_link, map -> odom on /tf) publish rate [Hz]; 20 Hz like the "
                             "Create 3's odom and the navigator's control loop (the driver integrates every "
                             "15 ms sensor frame whatever this rate)", {"range": (1.0, 200.0)}),
    "odom_frame": ("odom", "frame id of odom (REP 105); namespaced robots use a prefix"),
    "base_frame": ("base_link", "child frame id of odom"),
    "frame_prefix": ("", "prefix of odom_frame and base_frame, e.g. 'r1/' (the team launcher sets '<robot>/')"),
    "map_frame": ("map", "world frame id: parent of odom_frame (map -> odom from mocap/pose, on /tf)"),
    "mocap_tf_timeout_s": (1.0, "map -> odom is sent only while the last motion-capture pose is younger "
                                "than this [s]", {"range": (0.01, 60.0)}),
    "enable_stamped_cmd_vel": (False, "false: cmd_vel is geometry_msgs/Twist; true: geometry_msgs/TwistStamped "
                                      "(Nav2's parameter of the same name)"),
    "autostart": (True, "configure and activate at start"),
}


class CreateDriverNode(BaseDriverNode):
    """Lifecycle wrapper of :class:`dhc_hardware.create.driver.CreateDriver`."""

    def __init__(self):
        super().__init__("create_driver")
        self.p = declare_parameters(self, PARAMETERS, apply=self._apply_parameters)
        self._last_hazard = None
        self._clamp_reported = 0
        self.odom_pub = self.create_lifecycle_publisher(Odometry, "odom", RELIABLE)
        self.hazard_pub = self.create_lifecycle_publisher(CreateHazards, "hazards", RELIABLE)
        self.battery_pub = self.create_lifecycle_publisher(BatteryState, "battery", RELIABLE)
        self.diag_pub = self.create_lifecycle_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        if self.p["enable_stamped_cmd_vel"]:
            self.create_subscription(TwistStamped, "cmd_vel", lambda m: self._on_cmd_vel(m.twist), RELIABLE)
        else:
            self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, RELIABLE)
        self.frames = BaseFrames(self, self.p["map_frame"], self._frame("odom_frame"), self._frame("base_frame"),
                                 mocap_timeout_s=self.p["mocap_tf_timeout_s"])
        self.create_service(Trigger, "resume_safe", self._on_resume_safe)
        lifecycle_autostart(self)

    def _apply_parameters(self, changes):
        """Runtime set of dynamic parameters: re-applied to the running driver (configure reads ``self.p``)."""
        driver = self.base
        if driver is not None:
            driver.reconfigure(**changes)       # HardwareConfigError (a ValueError) refuses the set

    # lifecycle ------------------------------------------------------------------------
    def on_configure(self, state):
        from dhc_hardware.errors import HardwareError
        from dhc_hardware.factory import open_create_driver
        try:
            self.base = open_create_driver(self.p)
        except HardwareError as exc:
            self.get_logger().error(f"cannot configure the Create driver: {exc}")
            return TransitionCallbackReturn.FAILURE
        if not self.base.wait_connected(3.0):
            self.get_logger().warning(f"Create on {self.p['port']} not answering yet; the driver keeps retrying")
        return TransitionCallbackReturn.SUCCESS

    def timer_specs(self):
        return [(1.0 / self.p["odom_rate_hz"], self._publish_odom), (0.1, self._publish_hazards),
                (1.0, self._publish_slow)]

    # callbacks --------------------------------------------------------------------------
    def _on_cmd_vel(self, msg):
        if not self.active:                     # configured or not: an inactive driver does not move
            self.get_logger().warning("cmd_vel while the driver is not active; dropped",
                                      throttle_duration_sec=5.0)
            return
        if self.base is None:
            return
        res = self.base.set_velocity(msg.linear.x, msg.angular.z)
        if res.clamped:
            self._clamp_reported += 1
            self.get_logger().warning(
                f"cmd_vel ({msg.linear.x:.3f} m/s, {msg.angular.z:.3f} rad/s) clamped to wheels "
                f"L {res.left_mm_s} / R {res.right_mm_s} mm/s", throttle_duration_sec=5.0)
        if not res.sent and res.reason:
            self.get_logger().warning(f"cmd_vel not sent: {res.reason}", throttle_duration_sec=5.0)

    def _on_resume_safe(self, request, response):
        from dhc_hardware.errors import DeviceStateError
        if self.base is None:
            response.success, response.message = False, "driver not configured"
            return response
        try:
            self.base.resume_safe()
            response.success, response.message = True, "back in Safe mode"
        except DeviceStateError as exc:
            response.success, response.message = False, str(exc)
        return response

    def _frame(self, name):
        return f"{self.p['frame_prefix']}{self.p[name]}"

    def _publish_odom(self):
        if self.base is None or not self.active:
            return
        est = self.base.odometry()
        m = Odometry()
        m.header.stamp = self.get_clock().now().to_msg()
        m.header.frame_id = self._frame("odom_frame")
        m.child_frame_id = self._frame("base_frame")
        m.pose.pose.position.x, m.pose.pose.position.y = est.x_m, est.y_m
        m.pose.pose.orientation.z = math.sin(est.theta_rad / 2.0)
        m.pose.pose.orientation.w = math.cos(est.theta_rad / 2.0)
        pc = est.pose_covariance          # (x, y, theta) 3x3 -> 6x6 (x, y, z, roll, pitch, yaw)
        cov = [0.0] * 36
        idx = (0, 1, 5)
        for i in range(3):
            for j in range(3):
                cov[idx[i] * 6 + idx[j]] = float(pc[i * 3 + j])
        for k in (2, 3, 4):
            cov[k * 6 + k] = 1e6           # not estimated (planar robot)
        m.pose.covariance = cov
        m.twist.twist.linear.x, m.twist.twist.angular.z = est.v_mps, est.w_radps
        tc = est.twist_covariance
        tcov = [0.0] * 36
        tcov[0], tcov[5], tcov[30], tcov[35] = float(tc[0]), float(tc[1]), float(tc[2]), float(tc[3])
        m.twist.covariance = tcov
        self.odom_pub.publish(m)
        self.frames.publish(m.header.stamp, est.x_m, est.y_m, est.theta_rad)

    def _publish_hazards(self):
        if self.base is None or not self.active:
            return
        st = self.base.status()
        h = CreateHazards()
        h.header.stamp = self.get_clock().now().to_msg()
        h.header.frame_id = self._frame("base_frame")
        if st.bumps:
            h.bump_left, h.bump_right = bool(st.bumps[0]), bool(st.bumps[1])
        if st.wheel_drops:
            h.wheel_drop_left, h.wheel_drop_right = bool(st.wheel_drops[0]), bool(st.wheel_drops[1])
        if st.cliffs:
            h.cliff_left, h.cliff_front_left, h.cliff_front_right, h.cliff_right = (bool(c) for c in st.cliffs)
        h.oi_mode = int(st.oi_mode) if st.oi_mode is not None else 0
        h.stop_reason = st.passive_reason or ("" if st.state == "ok" else st.state)
        key = (h.bump_left, h.bump_right, h.wheel_drop_left, h.wheel_drop_right, h.cliff_left,
               h.cliff_front_left, h.cliff_front_right, h.cliff_right, h.oi_mode, h.stop_reason)
        if key != self._last_hazard and self._last_hazard is not None and h.stop_reason:
            self.get_logger().error(f"Create stopped: {h.stop_reason} (OI mode {h.oi_mode})")
        self._last_hazard = key
        self.hazard_pub.publish(h)

    def _publish_slow(self):
        if self.base is None or not self.active:
            return
        st = self.base.status()
        now = self.get_clock().now().to_msg()
        b = BatteryState()
        b.header.stamp = now
        nan = float("nan")
        if st.battery is not None:
            bat = st.battery
            b.voltage = nan if bat.voltage_v is None else float(bat.voltage_v)
            b.current = nan if bat.current_a is None else float(bat.current_a)
            b.charge = nan if bat.charge_ah is None else float(bat.charge_ah)
            b.capacity = nan if bat.capacity_ah is None else float(bat.capacity_ah)
            b.percentage = nan if bat.percentage is None else float(bat.percentage)
            b.temperature = nan if bat.temperature_c is None else float(bat.temperature_c)
        b.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_NIMH
        b.present = st.battery is not None
        self.battery_pub.publish(b)
        level = {"ok": DiagnosticStatus.OK, "passive": DiagnosticStatus.WARN}.get(st.state, DiagnosticStatus.ERROR)
        values = {k: getattr(st, k) for k in ("state", "oi_mode", "passive_reason", "last_frame_age_s",
                                                "good_frames", "corrupt_frames", "bytes_discarded",
                                                "reconnect_count", "stream_restarts", "stop_confirmed",
                                                "stop_sequences", "last_stop_confirm_s", "passive_for_s",
                                                "auto_resumes", "commands_clamped",
                                                "commands_rejected", "deadman_stops", "wheel_command_mm_s",
                                                "last_error")}
        arr = DiagnosticArray()
        arr.header.stamp = now
        arr.status = [diagnostics_status(diagnostics_name(self, "iRobot Create"), self.p["port"], level,
                                         st.state, values)]
        self.diag_pub.publish(arr)


def main(args=None):
    return run_node(CreateDriverNode, args)
