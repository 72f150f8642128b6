"""The ROS interface of a fake iRobot Create 3 (fake-hardware mode).

:class:`FakeCreate3Interface` puts a :class:`dhc_hardware.create3.fake.FakeCreate3` behind
the topics a real Create 3 offers under its namespace, with the robot's QoS
(SensorDataQoS for what it subscribes, SensorDataQoS().reliable() for what it publishes):

* ``cmd_vel`` (geometry_msgs/Twist) and ``cmd_vel_stamped`` (TwistStamped, firmware I.x) in;
* ``odom`` (nav_msgs/Odometry, frames odom -> base_link, 20 Hz), ``hazard_detection``
  (irobot_create_msgs/HazardDetectionVector, ``hazard_rate_hz``), ``kidnap_status``,
  ``dock_status`` and ``battery_state`` (sensor_msgs/BatteryState, 1 Hz) out.

The fake world hosts one per ``base: create3`` robot (its pose is the ground truth of
mocap and of the fake cameras); ``fake_create3`` runs one on its own for tests and for
trying the bridge without a world. Neither the actions (dock, undock, drive_distance,
rotate_angle, navigate_to_position) nor the robot's other topics are faked.
"""
import math

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import BatteryState

from dhc_ros_util import RELIABLE, declare_parameters, run_node

#: What the robot subscribes with (rclcpp::SensorDataQoS()).
ROBOT_SUB_QOS = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE)
#: What the robot publishes with (rclcpp::SensorDataQoS().reliable()).
ROBOT_PUB_QOS = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)


class FakeCreate3Interface:
    """Publishers, subscription and timers of one fake Create 3 on ``node``.

    Parameters
    ----------
    node : rclpy.node.Node
    model : dhc_hardware.create3.fake.FakeCreate3
    namespace : str
        The robot's namespace (absolute, e.g. ``/r2/create3``, or relative to ``node``).
    odom_rate_hz, hazard_rate_hz : float
        Hz (the real robot: 20 and 62).
    """

    def __init__(self, node, model, namespace, odom_rate_hz=20.0, hazard_rate_hz=20.0):
        from irobot_create_msgs.msg import DockStatus, HazardDetection, HazardDetectionVector, KidnapStatus
        self._types = (DockStatus, HazardDetection, HazardDetectionVector, KidnapStatus)
        self.node, self.model = node, model
        ns = namespace.rstrip("/")
        self.odom_pub = node.create_publisher(Odometry, f"{ns}/odom", ROBOT_PUB_QOS)
        self.hazard_pub = node.create_publisher(HazardDetectionVector, f"{ns}/hazard_detection", ROBOT_PUB_QOS)
        self.kidnap_pub = node.create_publisher(KidnapStatus, f"{ns}/kidnap_status", ROBOT_PUB_QOS)
        self.dock_pub = node.create_publisher(DockStatus, f"{ns}/dock_status", ROBOT_PUB_QOS)
        self.battery_pub = node.create_publisher(BatteryState, f"{ns}/battery_state", ROBOT_PUB_QOS)
        node.create_subscription(Twist, f"{ns}/cmd_vel", self._on_cmd_vel, ROBOT_SUB_QOS)
        node.create_subscription(TwistStamped, f"{ns}/cmd_vel_stamped", self._on_cmd_vel_stamped, ROBOT_SUB_QOS)
        node.create_timer(1.0 / float(odom_rate_hz), self._publish_odom)
        node.create_timer(1.0 / float(hazard_rate_hz), self._publish_hazards)
        node.create_timer(1.0, self._publish_slow)

    def _on_cmd_vel(self, msg):
        self.model.command(msg.linear.x, msg.angular.z)

    def _on_cmd_vel_stamped(self, msg):
        self.model.command(msg.twist.linear.x, msg.twist.angular.z)

    def _publish_odom(self):
        if self.model.odom_stalled:
            return
        x, y, th, v, w = self.model.odometry()
        m = Odometry()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.header.frame_id, m.child_frame_id = "odom", "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y = x, y
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(th / 2.0), math.cos(th / 2.0)
        m.twist.twist.linear.x, m.twist.twist.angular.z = v, w
        self.odom_pub.publish(m)

    def _publish_hazards(self):
        _, HazardDetection, HazardDetectionVector, KidnapStatus = self._types
        stamp = self.node.get_clock().now().to_msg()
        vec = HazardDetectionVector()
        vec.header.stamp, vec.header.frame_id = stamp, "base_link"
        for h in self.model.hazards():
            d = HazardDetection()
            d.header.stamp, d.header.frame_id, d.type = stamp, h.frame_id, h.type
            vec.detections.append(d)
        self.hazard_pub.publish(vec)
        k = KidnapStatus()
        k.header.stamp, k.header.frame_id, k.is_kidnapped = stamp, "base_link", self.model.kidnapped
        self.kidnap_pub.publish(k)

    def _publish_slow(self):
        DockStatus = self._types[0]
        stamp = self.node.get_clock().now().to_msg()
        d = DockStatus()
        d.header.stamp, d.header.frame_id = stamp, "base_link"
        d.dock_visible = d.is_docked = False
        self.dock_pub.publish(d)
        volt, cur, charge, cap, pct, temp = self.model.battery()
        b = BatteryState()
        b.header.stamp = stamp
        b.voltage, b.current, b.charge, b.capacity, b.percentage, b.temperature = volt, cur, charge, cap, pct, temp
        b.design_capacity = cap
        b.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        b.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LION
        b.present = True
        self.battery_pub.publish(b)


def apply_fault(model, fault, value):
    """Apply one fault-topic fault to a fake Create 3; False if it has no such fault."""
    on = value.lower() in ("1", "true", "on")
    actions = {"wheel_drop": model.set_wheel_drop, "cliff": model.set_cliff, "bump": model.set_bump,
               "kidnap": model.set_kidnap, "stall": model.stall_odom, "odom_stall": model.stall_odom}
    if fault not in actions:
        return False
    actions[fault](on)
    return True


FAULTS = ("bump", "cliff", "kidnap", "odom_stall", "stall", "wheel_drop")

PARAMETERS = {
    "robot_namespace": ("create3", "namespace of the fake robot's topics (relative to this node's)"),
    "start_pose": ([0.0, 0.0, 0.0], "start pose [x m, y m, yaw rad]; the origin of the robot's odom"),
    "odom_rate_hz": (20.0, "odom rate (the real robot: 20) [Hz]", {"range": (0.1, 1000.0)}),
    "hazard_rate_hz": (20.0, "hazard_detection and kidnap_status rate (the real robot: 62) [Hz]",
                       {"range": (0.1, 1000.0)}),
}


class FakeCreate3Node(Node):
    """One fake Create 3 on its own; faults on ``fault`` (std_msgs/String ``"<fault> <value>"``,
    fault one of :data:`FAULTS`)."""

    def __init__(self):
        super().__init__("fake_create3")
        from std_msgs.msg import String

        from dhc_hardware.create3.fake import FakeCreate3
        self.p = declare_parameters(self, PARAMETERS)
        self.model = FakeCreate3(tuple(self.p["start_pose"]))
        self.iface = FakeCreate3Interface(self, self.model, self.p["robot_namespace"],
                                          self.p["odom_rate_hz"], self.p["hazard_rate_hz"])
        self.create_subscription(String, "fault", self._on_fault, RELIABLE)

    def _on_fault(self, msg):
        parts = msg.data.split()
        if len(parts) != 2 or not apply_fault(self.model, parts[0], parts[1]):
            self.get_logger().warning(f"fault {msg.data!r} ignored: expected '<fault> <value>', fault in {FAULTS}")
            return
        self.get_logger().warning(f"injected fault: {msg.data}")


def main(args=None):
    return run_node(FakeCreate3Node, args)
