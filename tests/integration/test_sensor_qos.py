"""QoS matrix over real DDS: every sensor input of every node connects to, and receives
from, both a best-effort publisher (vrpn_mocap, ``rclcpp::SensorDataQoS`` drivers) and a
reliable one (our fake world and drivers).

"Connects" is the publisher's matched-subscription count (DDS matches a reader only when
the QoS are compatible: a RELIABLE reader never matches a BEST_EFFORT writer). "Receives"
is the node acting on the data: the value each publisher sent shows up in the node's
output (navigator: ``task_status`` position and ``ready``; auction: it starts, which
needs the pose; triangulation: the rig pose of the observation; markers: the robot
arrow; create3_bridge: the relayed odometry and battery).
"""
import math

import numpy as np
import pytest

from rosutil import publish_stereo_pair, spin_until

KINDS = ("best_effort", "reliable")


def publisher_qos(kind, depth=10):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, durability=DurabilityPolicy.VOLATILE,
                      reliability=ReliabilityPolicy.BEST_EFFORT if kind == "best_effort" else ReliabilityPolicy.RELIABLE)


def latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def pose_msg(node, x, y, yaw=0.0, frame="map"):
    from geometry_msgs.msg import PoseStamped
    m = PoseStamped()
    m.header.stamp = node.get_clock().now().to_msg()
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y = float(x), float(y)
    m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def joint_msg(node, pan):
    from sensor_msgs.msg import JointState
    j = JointState()
    j.header.stamp = node.get_clock().now().to_msg()
    j.name, j.position = ["pan_joint"], [float(pan)]
    return j


def connected(node, *pubs, timeout=20):
    """Every publisher is matched by exactly one subscription (the node under test)."""
    return spin_until(node, lambda: all(p.get_subscription_count() == 1 for p in pubs), timeout)


@pytest.fixture(scope="module")
def lab_bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    out = tmp_path_factory.mktemp("bundle") / "lab"
    build_bundle(load_scenario("vii-lab"), out, workers=1, progress=False)
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_navigator_pose_and_joint_states(kind, ros, start_node, tmp_path, lab_bundle):
    from dhc_interfaces.msg import LandmarkEstimateArray, TaskStatus
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    proc = start_node("dhc_navigation", "navigator", "/r1",
                      dict(bundle_path=str(lab_bundle), robot_id="r1", teammates="['']"), tmp_path)
    pose_pub = ros.create_publisher(PoseStamped, "/r1/mocap/pose", publisher_qos(kind))
    joint_pub = ros.create_publisher(JointState, "/r1/joint_states", publisher_qos(kind))
    est_pub = ros.create_publisher(LandmarkEstimateArray, "/r1/landmarks/estimates", 10)
    ros.create_service(Trigger, "/r1/stereo/capture", lambda req, res: res)
    statuses = []
    ros.create_subscription(TaskStatus, "/r1/task_status", statuses.append, 50)
    assert connected(ros, pose_pub, joint_pub, timeout=60), proc.log()
    x, y = 0.37, -0.81

    def tick():
        pose_pub.publish(pose_msg(ros, x, y))
        joint_pub.publish(joint_msg(ros, 0.1))
        est_pub.publish(LandmarkEstimateArray())
        return bool(statuses) and statuses[-1].ready and statuses[-1].position.x == x

    assert spin_until(ros, tick, 30, step_s=0.05), proc.log()
    # ready = pose, pan angle (joint_states), estimates and the capture service all heard
    assert statuses[-1].position.y == y and statuses[-1].ready


@pytest.mark.parametrize("kind", KINDS)
def test_auction_pose(kind, ros, start_node, tmp_path, lab_bundle):
    from dhc_interfaces.msg import NavigationTask, TaskStatus
    from geometry_msgs.msg import PoseStamped
    proc = start_node("dhc_auction", "auction_coordinator", "/r1",
                      dict(bundle_path=str(lab_bundle), robot_id="r1", team_names="['r1']", teammates="['']",
                           start_x=0.0, start_y=-1.2), tmp_path)
    pose_pub = ros.create_publisher(PoseStamped, "/r1/mocap/pose", publisher_qos(kind))
    status_pub = ros.create_publisher(TaskStatus, "/r1/task_status", 10)
    tasks = []
    ros.create_subscription(NavigationTask, "/r1/auction/task", tasks.append, latched())
    assert connected(ros, pose_pub, timeout=60), proc.log()

    def tick():
        pose_pub.publish(pose_msg(ros, 0.0, -1.2, 1.5708))
        status_pub.publish(TaskStatus(robot_id="r1", ready=True))
        return bool(tasks)

    # the auction starts (and hands out the first task) only once it knows the robot's position
    assert spin_until(ros, tick, 30, step_s=0.05), proc.log()
    assert "auction started" in proc.log()


def render_pair(bundle, x, y, pan):
    """A stereo pair of the lab's red ball seen from (x, y) facing +x with the given pan."""
    from dhc_hardware.factory import stereo_calibration
    from dhc_hardware.vision.colors import default_color_table
    from dhc_hardware.vision.renderer import SyntheticStereoRenderer
    from dhc_hardware.vision.rig import RigMount, RigPose
    from planner_core.bundle import load_bundle
    lm = load_bundle(bundle).landmarks
    red = np.asarray(lm.means[list(lm.colors).index("red")])
    cam = stereo_calibration(dict(downsample=24, ideal_fov_deg=54.18, ideal_baseline_m=0.12)).rectified_camera()
    renderer = SyntheticStereoRenderer(cam, [0], [default_color_table()["red"].bgr], [red], seed=3)
    return renderer.render(RigPose.from_robot(x, y, 0.0, pan, RigMount(height=0.30, tilt=0.2)))


def red_position(bundle):
    from planner_core.bundle import load_bundle
    lm = load_bundle(bundle).landmarks
    return np.asarray(lm.means[list(lm.colors).index("red")])


def test_triangulation_pose_joint_states_and_images(ros, start_node, tmp_path, lab_bundle):
    """One node (``image_reliability: best_effort``); per phase every input comes from one kind of
    publisher only, with its own rig pose and pan angle, and the observation carries that rig pose."""
    from dhc_interfaces.msg import LandmarkEstimateArray, StereoObservation
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import Image, JointState
    proc = start_node("dhc_triangulation", "triangulation_kf", "/r1",
                      dict(bundle_path=str(lab_bundle), robot_id="r1", ideal_fov_deg=54.18, mount_tilt_rad=0.2,
                           image_reliability="best_effort"), tmp_path)
    est, obs = [], []
    ros.create_subscription(LandmarkEstimateArray, "/r1/landmarks/estimates", est.append, 10)
    ros.create_subscription(StereoObservation, "/r1/landmarks/observations", obs.append, 10)
    assert spin_until(ros, lambda: len(est) > 0, 90), proc.log()     # start-up (scipy import) under load
    red = red_position(lab_bundle)
    for kind, dx, pan in (("best_effort", -0.40, 0.0), ("reliable", -0.45, 0.05)):
        pose_pub = ros.create_publisher(PoseStamped, "/r1/mocap/pose", publisher_qos(kind))
        joint_pub = ros.create_publisher(JointState, "/r1/joint_states", publisher_qos(kind))
        img_pubs = [ros.create_publisher(Image, f"/r1/stereo/{s}/image_raw", publisher_qos(kind, 5))
                    for s in ("left", "right")]
        assert connected(ros, pose_pub, joint_pub, *img_pubs), (kind, proc.log())
        x, y = red[0] + dx, red[1]
        left, right = render_pair(lab_bundle, x, y, pan)

        def state():
            pose_pub.publish(pose_msg(ros, x, y))
            joint_pub.publish(joint_msg(ros, pan))

        for _ in range(8):                   # the rig is still for longer than rig_still_window_s
            state()
            spin_until(ros, lambda: False, 0.05)
        n = len(obs)
        publish_stereo_pair(ros, img_pubs, left, right)

        def fused():
            state()
            return len(obs) > n
        assert spin_until(ros, fused, 20, step_s=0.05), (kind, proc.log())
        o = obs[n]
        assert (o.rig_pose.position.x, o.rig_pose.position.y) == pytest.approx((x, y), abs=1e-6), kind
        assert np.linalg.norm([o.point.x - red[0], o.point.y - red[1], o.point.z - red[2]]) < 0.05, kind
        for p in (pose_pub, joint_pub, *img_pubs):
            ros.destroy_publisher(p)
    assert proc.alive()


def test_markers_pose(ros, start_node, tmp_path):
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import MarkerArray
    proc = start_node("dhc_visualization", "mission_markers", "/", {"robot_names": "['r1']", "rate": 5.0}, tmp_path)
    got = []
    ros.create_subscription(MarkerArray, "/mission/markers", got.append, latched())
    for kind, x in (("best_effort", 0.25), ("reliable", 0.65)):
        pub = ros.create_publisher(PoseStamped, "/r1/mocap/pose", publisher_qos(kind))
        assert connected(ros, pub, timeout=60), (kind, proc.log())

        def shown():
            pub.publish(pose_msg(ros, x, 1.0))
            arrows = [m for a in got[-1:] for m in a.markers if m.ns == "robot"]
            return bool(arrows) and arrows[0].pose.position.x == x
        assert spin_until(ros, shown, 30, step_s=0.05), (kind, proc.log())
        ros.destroy_publisher(pub)


def test_create3_bridge_odom_and_battery(ros, start_node, tmp_path):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import BatteryState
    proc = start_node("dhc_create3_bridge", "create3_bridge", "/r1", {}, tmp_path)
    odom, battery = [], []
    ros.create_subscription(Odometry, "/r1/odom", odom.append, 10)
    ros.create_subscription(BatteryState, "/r1/battery", battery.append, 10)
    for kind, x, charge in (("best_effort", 0.11, 0.61), ("reliable", 0.22, 0.72)):
        odom_pub = ros.create_publisher(Odometry, "/r1/create3/odom", publisher_qos(kind))
        bat_pub = ros.create_publisher(BatteryState, "/r1/create3/battery_state", publisher_qos(kind))
        assert connected(ros, odom_pub, bat_pub, timeout=60), (kind, proc.log())

        def relayed():
            m = Odometry()
            m.header.stamp = ros.get_clock().now().to_msg()
            m.pose.pose.position.x = x
            m.pose.pose.orientation.w = 1.0
            odom_pub.publish(m)
            bat_pub.publish(BatteryState(percentage=charge))
            return (bool(odom) and odom[-1].pose.pose.position.x == x
                    and bool(battery) and abs(battery[-1].percentage - charge) < 1e-6)
        assert spin_until(ros, relayed, 30, step_s=0.05), (kind, proc.log())
        ros.destroy_publisher(odom_pub)
        ros.destroy_publisher(bat_pub)
