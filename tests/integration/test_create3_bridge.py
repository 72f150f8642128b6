"""create3_bridge over real DDS against the fake Create 3 (fake_create3): driving, clamping,
a cliff and an odom stall handled the way create_driver handles a cliff and a feedback loss."""
import math
import time

import pytest

from rosutil import get_parameter, set_parameter, spin_until


@pytest.fixture
def create3_setup(ros, start_node, tmp_path):
    from dhc_interfaces.msg import CreateHazards
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    robot = start_node("dhc_fake_world", "fake_create3", "/r1", {"start_pose": "[0.0, 0.0, 0.0]"}, tmp_path)
    bridge = start_node("dhc_create3_bridge", "create3_bridge", "/r1", {"max_speed_mps": 0.3}, tmp_path)
    best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    state = {"odom": [], "hazards": [], "robot_cmd": [], "robot_odom": []}
    ros.create_subscription(Odometry, "/r1/odom", state["odom"].append, 10)
    ros.create_subscription(CreateHazards, "/r1/hazards", state["hazards"].append, 10)
    ros.create_subscription(Twist, "/r1/create3/cmd_vel", lambda m: state["robot_cmd"].append((time.monotonic(), m)),
                            best_effort)
    ros.create_subscription(Odometry, "/r1/create3/odom", state["robot_odom"].append, best_effort)
    pub = ros.create_publisher(Twist, "/r1/cmd_vel", 10)
    fault = ros.create_publisher(String, "/r1/fault", 10)

    def drive(v, w, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            t = Twist()
            t.linear.x, t.angular.z = float(v), float(w)
            pub.publish(t)
            spin_until(ros, lambda: False, 0.05)

    def inject(text):
        fault.publish(String(data=text))
        return time.monotonic()

    ok = spin_until(ros, lambda: state["hazards"] and state["hazards"][-1].oi_mode == 2
                    and state["hazards"][-1].stop_reason == "", 30)
    assert ok, bridge.log() + robot.log()
    assert spin_until(ros, lambda: fault.get_subscription_count() > 0, 10)   # faults must not be lost
    # The bridge is ready (hazards above) once it has the robot's odometry, which says nothing
    # of the command path (test -> bridge -> robot cmd_vel, discovered separately). So prove
    # the whole path first: drive until the robot reports motion, then stop. (CI runs K and L
    # failed here for another reason: the executor stall of test_ros_util_executor.py.)
    end = time.monotonic() + 30.0
    while time.monotonic() < end and not (state["robot_odom"] and state["robot_odom"][-1].twist.twist.linear.x > 0.1):
        drive(0.2, 0.0, 0.05)
    assert state["robot_odom"][-1].twist.twist.linear.x > 0.1, bridge.log() + robot.log()
    end = time.monotonic() + 10.0
    while time.monotonic() < end and abs(state["robot_odom"][-1].twist.twist.linear.x) > 1e-6:
        drive(0.0, 0.0, 0.05)
    assert abs(state["robot_odom"][-1].twist.twist.linear.x) < 1e-6, bridge.log() + robot.log()
    yield robot, bridge, state, drive, inject


def first_zero_after(cmds, t0):
    """Time of the stop that holds: the first zero command after the last non-zero one sent
    after ``t0`` (a deadman zero in between, when the loaded test loop is late, does not count)."""
    after = [(t, m) for t, m in cmds if t >= t0]
    moving = [t for t, m in after if m.linear.x != 0.0 or m.angular.z != 0.0]
    start = moving[-1] if moving else t0
    return next((t for t, m in after if t >= start and m.linear.x == 0.0 and m.angular.z == 0.0), None)


def test_bridge_drives_the_robot_and_relays_its_odometry(create3_setup, ros):
    robot, bridge, state, drive, inject = create3_setup
    x_start = state["robot_odom"][-1].pose.pose.position.x      # at rest after the fixture's check
    drive(0.2, 0.0, 2.0)
    drive(0.0, 0.0, 0.5)
    assert spin_until(ros, lambda: abs(state["robot_odom"][-1].twist.twist.linear.x) < 1e-6, 5)
    x_robot = state["robot_odom"][-1].pose.pose.position.x
    assert x_robot - x_start > 0.05                 # moved (how far depends on the load: the deadman is 0.2 s)
    # the relayed odom catches up with the robot's (both at rest now)
    assert spin_until(ros, lambda: abs(state["odom"][-1].pose.pose.position.x - x_robot) < 1e-6, 5)
    assert state["odom"][-1].header.frame_id == "odom" and state["odom"][-1].child_frame_id == "base_link"
    n = len(state["robot_cmd"])
    drive(5.0, 0.0, 0.5)
    sent = [m.linear.x for _, m in state["robot_cmd"][n:]]
    assert max(sent) == pytest.approx(0.3)                       # clamped to max_speed_mps
    assert "clamped" in bridge.log()
    assert bridge.alive() and robot.alive()


def test_types_on_the_wire_carry_the_released_type_hash(create3_setup, ros):
    import importlib.util
    import pathlib
    spec = importlib.util.spec_from_file_location(
        "hashes", pathlib.Path(__file__).parents[1] / "unit" / "test_irobot_create_msgs_hash.py")
    hashes = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hashes)
    robot, bridge, state, drive, inject = create3_setup
    infos = ros.get_subscriptions_info_by_topic("/r1/create3/hazard_detection")
    assert infos, "the bridge does not subscribe hazard_detection"
    assert str(infos[0].topic_type_hash) == hashes.UPSTREAM_HASHES["HazardDetectionVector"]


def test_cliff_stops_and_latches_until_resume_safe(create3_setup, ros):
    """Like create_driver's wheel drop / cliff: stop, report, refuse, resume only once clear."""
    from std_srvs.srv import Trigger
    robot, bridge, state, drive, inject = create3_setup
    drive(0.2, 0.0, 1.0)
    t0 = inject("cliff 1")
    assert spin_until(ros, lambda: state["hazards"][-1].stop_reason == "cliff", 5), bridge.log()
    h = state["hazards"][-1]
    assert h.oi_mode == 1 and h.cliff_front_left and h.cliff_front_right
    assert spin_until(ros, lambda: first_zero_after(state["robot_cmd"], t0) is not None, 2)
    latency = first_zero_after(state["robot_cmd"], t0) - t0
    print(f"cliff -> zero command to the robot: {latency * 1e3:.0f} ms")
    held = len(state["robot_cmd"])
    drive(0.2, 0.0, 1.0)                                         # refused while latched
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for _, m in state["robot_cmd"][held:])
    assert abs(state["robot_odom"][-1].twist.twist.linear.x) < 1e-6
    client = ros.create_client(Trigger, "/r1/resume_safe")
    assert client.wait_for_service(timeout_sec=5)

    def call():
        fut = client.call_async(Trigger.Request())
        assert spin_until(ros, fut.done, 5)
        return fut.result()
    res = call()
    assert not res.success and "cliff" in res.message
    inject("cliff 0")
    assert spin_until(ros, lambda: not state["hazards"][-1].cliff_front_left, 5)
    assert state["hazards"][-1].stop_reason == "cliff"           # still latched
    assert call().success
    assert spin_until(ros, lambda: state["hazards"][-1].stop_reason == "", 5)
    drive(0.2, 0.0, 1.0)
    assert state["robot_odom"][-1].twist.twist.linear.x > 0.15
    assert "Create 3 stopped: cliff" in bridge.log() and bridge.alive()


def test_odom_stall_stops_the_robot_and_recovers_after_confirming_the_stop(create3_setup, ros):
    """Like create_driver's 'no feedback': zero wheels, refuse cmd_vel; afterwards the stop is
    confirmed from the robot's odometry before cmd_vel is accepted again."""
    robot, bridge, state, drive, inject = create3_setup
    drive(0.2, 0.0, 1.0)
    t0 = inject("odom_stall 1")
    end = time.monotonic() + 5.0
    while time.monotonic() < end and state["hazards"][-1].stop_reason != "no feedback":
        drive(0.2, 0.0, 0.05)                                    # the navigator keeps commanding
    h = state["hazards"][-1]
    assert h.stop_reason == "no feedback" and h.oi_mode == 0, bridge.log()
    assert spin_until(ros, lambda: first_zero_after(state["robot_cmd"], t0) is not None, 2)
    latency = first_zero_after(state["robot_cmd"], t0) - t0
    print(f"odom stall -> zero command to the robot: {latency * 1e3:.0f} ms (feedback_timeout_s 0.5)")
    held = len(state["robot_cmd"])
    drive(0.2, 0.0, 1.0)                                         # refused while there is no odometry
    assert len(state["robot_cmd"]) > held                        # the stop is repeated (best effort)
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for _, m in state["robot_cmd"][held:])
    n = len(state["robot_odom"])
    inject("odom_stall 0")
    assert spin_until(ros, lambda: len(state["robot_odom"]) > n, 5)
    assert abs(state["robot_odom"][-1].twist.twist.linear.x) < 1e-6   # it had stopped on the zero command
    assert spin_until(ros, lambda: state["hazards"][-1].stop_reason == "", 5), bridge.log()
    drive(0.2, 0.0, 1.0)
    assert state["robot_odom"][-1].twist.twist.linear.x > 0.15
    assert bridge.alive() and robot.alive()


def test_robot_side_timeout_stops_the_robot_when_the_bridge_dies(create3_setup, ros):
    """The Create 3's own cmd_vel timeout (0.5 s) is the second line behind our deadman."""
    robot, bridge, state, drive, inject = create3_setup
    drive(0.2, 0.0, 1.0)
    import os
    import signal
    os.killpg(bridge.proc.pid, signal.SIGKILL)                   # no last zero command
    bridge.proc.wait(5)
    t0 = time.monotonic()
    assert spin_until(ros, lambda: abs(state["robot_odom"][-1].twist.twist.linear.x) < 1e-6, 5)
    print(f"bridge killed -> robot stopped by its own timeout: {(time.monotonic() - t0) * 1e3:.0f} ms")
    assert time.monotonic() - t0 >= 0.4


def test_stamped_commands_drive_the_robot_on_cmd_vel_stamped(ros, start_node, tmp_path):
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    start_node("dhc_fake_world", "fake_create3", "/r1", {}, tmp_path)
    bridge = start_node("dhc_create3_bridge", "create3_bridge", "/r1", {"robot_cmd_vel_stamped": True}, tmp_path)
    best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    stamped, odom = [], []
    ros.create_subscription(TwistStamped, "/r1/create3/cmd_vel_stamped", stamped.append, best_effort)
    ros.create_subscription(Odometry, "/r1/create3/odom", odom.append, best_effort)
    pub = ros.create_publisher(Twist, "/r1/cmd_vel", 10)
    end = time.monotonic() + 30.0                                   # discovery, stop confirmation, ramp
    while time.monotonic() < end and not (odom and odom[-1].twist.twist.linear.x > 0.1):
        t = Twist()
        t.linear.x = 0.2
        pub.publish(t)
        spin_until(ros, lambda: False, 0.05)
    assert odom[-1].twist.twist.linear.x > 0.1, bridge.log()
    assert stamped[-1].header.frame_id == "base_link" and stamped[-1].twist.linear.x == pytest.approx(0.2)
    assert ros.count_publishers("/r1/create3/cmd_vel") == 0


def moving_commands_while_driving(state, drive, v, bound_s=10.0):
    """Drive at ``v`` until the bridge sent the robot non-zero commands (at most ``bound_s``); their speeds."""
    n = len(state["robot_cmd"])
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        drive(v, 0.0, 0.2)
        sent = [m.linear.x for _, m in state["robot_cmd"][n:] if m.linear.x != 0.0]
        if len(sent) >= 3:
            return sent
    return sent


def test_runtime_parameter_sets_are_applied_or_refused_with_a_reason(create3_setup, ros):
    """ros2 param set, through the node's rcl_interfaces/SetParameters service: a speed limit is
    re-applied to the running bridge (the robot's commands are clamped to it from then on);
    a read-only, an out-of-range and a wrongly typed value are refused with a reason."""
    robot, bridge, state, drive, inject = create3_setup
    result = set_parameter(ros, "/r1/create3_bridge", "max_speed_mps", 0.1)
    assert result.successful, result.reason
    sent = moving_commands_while_driving(state, drive, 0.25)
    assert sent and max(sent) == pytest.approx(0.1)                 # the new limit clamps
    refused = {
        "max_speed_mps": (0.5, "out of range"),                       # range [0.01, 0.306]
        "robot_qos_depth": (7, "read-only"),
        "deadman_timeout_s": (1, "Wrong parameter type"),             # an integer for a double
    }
    for name, (value, reason) in refused.items():
        result = set_parameter(ros, "/r1/create3_bridge", name, value)
        assert not result.successful and reason in result.reason, (name, result.reason)
    assert get_parameter(ros, "/r1/create3_bridge", "max_speed_mps") == 0.1
    assert get_parameter(ros, "/r1/create3_bridge", "robot_qos_depth") == 5
    sent = moving_commands_while_driving(state, drive, 0.25)
    assert sent and max(sent) == pytest.approx(0.1)                 # the refused 0.5 changed nothing
    assert bridge.alive()


def test_out_of_range_start_up_value_is_refused_clearly(ros, start_node, tmp_path):
    bridge = start_node("dhc_create3_bridge", "create3_bridge", "/r1", {"max_speed_mps": 0.5}, tmp_path)
    deadline = time.monotonic() + 60.0
    while bridge.alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not bridge.alive() and bridge.proc.returncode == 1
    log = bridge.log()
    assert "ParameterError" in log and "max_speed_mps" in log and "range [0.01, 0.306]" in log, log


def test_stamped_cmd_vel_drives_the_robot_and_the_deadman_still_stops_it(ros, start_node, tmp_path):
    """enable_stamped_cmd_vel: the bridge takes geometry_msgs/TwistStamped on cmd_vel (as Nav2 on
    Jazzy sends); when the stamped commands stop, the deadman sends the robot a zero."""
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    start_node("dhc_fake_world", "fake_create3", "/r1", {}, tmp_path)
    bridge = start_node("dhc_create3_bridge", "create3_bridge", "/r1", {"enable_stamped_cmd_vel": True}, tmp_path)
    best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    cmds = []
    ros.create_subscription(Twist, "/r1/create3/cmd_vel", lambda m: cmds.append((time.monotonic(), m)), best_effort)
    pub = ros.create_publisher(TwistStamped, "/r1/cmd_vel", 10)
    assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 30), bridge.log()
    types = {i.topic_type for i in ros.get_subscriptions_info_by_topic("/r1/cmd_vel")}
    assert types == {"geometry_msgs/msg/TwistStamped"}
    end = time.monotonic() + 30.0                                   # stop confirmation, then driving
    while time.monotonic() < end and not (cmds and cmds[-1][1].linear.x == pytest.approx(0.2)):
        t = TwistStamped()
        t.header.stamp = ros.get_clock().now().to_msg()
        t.header.frame_id = "base_link"
        t.twist.linear.x = 0.2
        pub.publish(t)
        spin_until(ros, lambda: False, 0.05)
    assert cmds and cmds[-1][1].linear.x == pytest.approx(0.2), bridge.log()
    silent = time.monotonic()
    assert spin_until(ros, lambda: any(t > silent and m.linear.x == 0.0 for t, m in cmds), 10), bridge.log()
def test_bridge_publishes_the_base_frames_and_robot_named_diagnostics(ros, start_node, tmp_path):
    """odom -> base_link from the robot's odometry and map -> odom from motion capture (map ->
    base_link = the mocap pose) under the robot's prefix; diagnostics on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from tf2_msgs.msg import TFMessage

    from dhc_ros_util.tf import TF_QOS, compose_planar, yaw_of
    robot = start_node("dhc_fake_world", "fake_create3", "/r1", {"start_pose": "[0.0, 0.0, 0.0]"}, tmp_path)
    bridge = start_node("dhc_create3_bridge", "create3_bridge", "/r1", {"frame_prefix": "r1/"}, tmp_path)
    tfs, names = {}, set()
    ros.create_subscription(TFMessage, "/tf", lambda m: tfs.update(
        {(t.header.frame_id, t.child_frame_id): t for t in m.transforms}), TF_QOS)
    ros.create_subscription(DiagnosticArray, "/diagnostics", lambda m: names.update(s.name for s in m.status), 10)
    mocap = ros.create_publisher(PoseStamped, "/r1/mocap/pose", 10)
    x, y, yaw = 1.25, -0.75, 2.0

    def play():
        p = PoseStamped()
        p.header.stamp, p.header.frame_id = ros.get_clock().now().to_msg(), "map"
        p.pose.position.x, p.pose.position.y = x, y
        p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        mocap.publish(p)
    ros.create_timer(0.05, play)
    keys = [("map", "r1/odom"), ("r1/odom", "r1/base_link")]
    assert spin_until(ros, lambda: all(k in tfs for k in keys), 60), (sorted(tfs), bridge.log() + robot.log())

    def planar(t):
        return (t.transform.translation.x, t.transform.translation.y, yaw_of(t.transform.rotation))

    def base_in_map():
        return compose_planar(planar(tfs[keys[0]]), planar(tfs[keys[1]]))
    spin_until(ros, lambda: math.dist(base_in_map()[:2], (x, y)) < 1e-3, 10)
    assert base_in_map() == pytest.approx((x, y, yaw), abs=1e-3)
    assert spin_until(ros, lambda: "r1/create3_bridge: iRobot Create 3" in names, 10), sorted(names)
