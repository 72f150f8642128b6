"""``servo_driver``: the stereo rig's pan servo (Dynamixel X, Protocol 2.0) as a lifecycle node.

Subscribes ``pan/command`` (std_msgs/Float64, rad, 0 = robot forward, counter-clockwise
positive); publishes ``joint_states`` (sensor_msgs/JointState) and ``diagnostics``.
All hardware access goes through :mod:`dhc_hardware` (factory + PanServoSupervisor, which
re-applies the configuration after a servo reboot / brown-out and reopens the port after
the adapter was unplugged); this node only maps topics and parameters to calls.
"""
import math
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from dhc_ros_util import RELIABLE, SENSOR_STREAM, declare_parameters, diagnostics_status, lifecycle_autostart, run_node
from dhc_ros_util import DIAGNOSTICS_TOPIC, diagnostics_name

PARAMETERS = {
    "use_fake_hardware": (False, "true: 'port' is the fake world's servo pty link"),
    "port": ("/dev/dhc_servo", "serial device of the Dynamixel bus (U2D2); /dev/dhc_servo is the link "
                               "made by the shipped udev rules (udev/99-dhc-serial.rules)"),
    "baud": (57600, "bus baud rate [bit/s]", {"range": (9600, 4500000)}),
    "servo_id": (1, "Dynamixel id of the pan servo", {"range": (0, 252)}),
    "timeout_s": (0.05, "reply timeout per transaction [s]", {"range": (0.001, 5.0)}),
    "retries": (3, "retries after a timeout or corrupted reply", {"range": (0, 100)}),
    "min_angle_rad": (-math.pi, "lowest accepted pan goal [rad]", {"range": (-3.141592653589793, 3.141592653589793)}),
    "max_angle_rad": (math.pi, "highest accepted pan goal [rad]", {"range": (-3.141592653589793, 3.141592653589793)}),
    "zero_offset_counts": (2048, "present-position count of pan angle 0 [counts] (X-series centre)",
                           {"range": (0, 4095)}),
    "profile_velocity_rad_s": (3.0, "pan speed limit of the motion profile [rad/s], 0 = servo maximum",
                               {"range": (0.0, 50.0)}),
    "publish_rate_hz": (20.0, "joint_states rate [Hz]", {"range": (0.1, 500.0)}),
    "joint_name": ("pan_joint", "joint name in joint_states"),
    "reconnect_period_s": (1.0, "retry period while the bus cannot be opened or was lost [s]",
                           {"range": (0.05, 60.0)}),
    "health_check_period_s": (0.5, "period of the torque / hardware-error read that detects a servo "
                                   "reboot or brown-out (also detected from the realtime tick) [s]",
                                   {"range": (0.05, 60.0)}),
    "eeprom_policy": ("normalise", "Drive Mode reverse / time-based bits or a Homing Offset found at "
                                   "configure: normalise (write them back, logged) or refuse (fail)"),
    "autostart": (True, "configure and activate at start"),
}


class ServoDriverNode(LifecycleNode):
    """Lifecycle wrapper of :class:`dhc_hardware.servo.PanServoSupervisor`."""

    def __init__(self):
        super().__init__("servo_driver")
        self.p = declare_parameters(self, PARAMETERS)
        self.active = False                     # lifecycle state "active": commands are executed
        self.driver = None
        # one bus, several executor threads (timers, the command subscription, lifecycle
        # services): every use of the driver holds this lock, so no transition can close
        # the port under a transaction in flight
        self._io = threading.Lock()
        self.errors = 0
        self.rejected = 0
        self._timers = []
        self._retry = None
        self.sub = self.create_subscription(Float64, "pan/command", self._on_command, RELIABLE)
        self.js_pub = self.create_lifecycle_publisher(JointState, "joint_states", SENSOR_STREAM)
        self.diag_pub = self.create_lifecycle_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        if not lifecycle_autostart(self) and self.p["autostart"]:
            self.get_logger().warning(f"servo bus {self.p['port']} not ready; retrying")
            self._retry = self.create_timer(self.p["reconnect_period_s"], self._retry_start)

    def _retry_start(self):
        if lifecycle_autostart(self):
            self._retry.cancel()
            self.get_logger().info("servo driver active")

    # lifecycle ------------------------------------------------------------------------
    def on_configure(self, state):
        from dhc_hardware.errors import HardwareError
        from dhc_hardware.factory import open_servo_supervisor
        try:
            with self._io:
                self.driver = open_servo_supervisor(self.p)
                self.driver.connect()
        except (HardwareError, OSError) as exc:
            self.get_logger().warning(f"cannot configure the servo: {exc}",
                                      throttle_duration_sec=10.0)
            self._close()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        # the timers are created once and idle while inactive: cancelling a timer from a
        # transition races the executor ("timer is canceled" raised in its thread)
        if not self._timers:
            self._timers = [self.create_timer(1.0 / self.p["publish_rate_hz"], self._publish_state),
                            self.create_timer(1.0, self._publish_diagnostics)]
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state):
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_process_exit(self):
        self._close()

    def _close(self):
        with self._io:
            if self.driver is not None:
                try:
                    self.driver.close()
                except OSError:
                    pass
                self.driver = None

    # callbacks -------------------------------------------------------------------------
    def _on_command(self, msg):
        if not self.active:                     # configured or not: an inactive driver does not move
            self.get_logger().warning("pan command while the driver is not active; dropped",
                                      throttle_duration_sec=5.0)
            return
        from dhc_hardware.errors import HardwareConfigError, HardwareError
        goal = float(msg.data)
        try:
            with self._io:
                if self.driver is None:
                    self.get_logger().warning("pan command while the servo is not configured; dropped",
                                              throttle_duration_sec=5.0)
                    return
                if not self.driver.set_goal(goal):
                    self.get_logger().warning(f"pan goal {goal:.3f} rad kept, not sent now: "
                                              f"{self.driver.status().last_error}",
                                              throttle_duration_sec=2.0)
        except HardwareConfigError as exc:
            self.rejected += 1
            self.get_logger().warning(f"pan goal {goal!r} rejected: {exc}")
        except (HardwareError, OSError) as exc:
            self.errors += 1
            self.get_logger().error(f"pan goal {goal:.3f} rad not sent: {exc}", throttle_duration_sec=2.0)

    def _publish_state(self):
        from dhc_hardware.errors import HardwareError
        if not self.active:
            return
        try:
            with self._io:
                if self.driver is None:
                    return
                state = self.driver.poll()   # also: reboot detection, reconnection
                if state is None:
                    self.errors += 1
                    self.get_logger().warning(f"servo: {self.driver.status().state}: "
                                              f"{self.driver.status().last_error}",
                                              throttle_duration_sec=2.0)
                    return
        except (HardwareError, OSError) as exc:
            self.errors += 1
            self.get_logger().warning(f"servo read failed: {exc}", throttle_duration_sec=2.0)
            return
        js = JointState()
        js.header.stamp = self.get_clock().now().to_msg()
        js.name = [self.p["joint_name"]]
        js.position = [float(state.position_rad)]
        js.velocity = [float(state.velocity_rad_s)]
        self.js_pub.publish(js)

    def _publish_diagnostics(self):
        if not self.active:
            return
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        with self._io:
            st = self.driver.status() if self.driver is not None else None
        if st is None:
            level, message, values = DiagnosticStatus.ERROR, "not configured", {}
        else:
            values = {k: getattr(st, k) for k in ("connected", "state", "reboots_detected", "reconnects",
                                                  "last_reboot_recovery_s", "last_reconnect_s",
                                                  "hardware_error", "last_error")}
            if st.driver is not None:
                values.update({k: getattr(st.driver, k) for k in st.driver.__dataclass_fields__})
            if st.latency is not None:
                values["ftdi_latency"] = st.latency.message
            level = {"ok": DiagnosticStatus.OK, "not answering": DiagnosticStatus.WARN}.get(
                st.state, DiagnosticStatus.ERROR)
            message = st.state
        values.update({"rejected_goals": self.rejected, "errors": self.errors})
        arr.status = [diagnostics_status(diagnostics_name(self, "pan servo"), self.p["port"], level, message, values)]
        self.diag_pub.publish(arr)


def main(args=None):
    return run_node(ServoDriverNode, args)
