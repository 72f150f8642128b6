"""A fake vrpn_mocap drives one robot's pose consumers (a small graph, not a mission).

The robot's team file names ``mocap_topic: /vrpn_mocap/tracker_r1/pose``; our launcher
starts r1's triangulation_kf, navigator and auction_coordinator from that team file (so
the remapping is the one the team file produces, parsed by rcl). The test publishes
what vrpn_mocap publishes: geometry_msgs/PoseStamped, best effort, frame ``world``, on
``/vrpn_mocap/<tracker>/pose``. Checked: the three nodes subscribe the tracker topic (and
nothing subscribes ``/r1/mocap/pose``); poses in another frame are dropped with a
warning and the nodes keep running; the world-frame pose reaches navigation (its
``task_status`` position), the auction (it starts, which needs the pose, and hands out a
task) and triangulation (the observation's rig pose).
"""
import pathlib

import numpy as np
import pytest
import yaml

from rosutil import publish_stereo_pair, spin_until
from test_sensor_qos import joint_msg, latched, pose_msg, publisher_qos, red_position, render_pair

TRACKER = "/vrpn_mocap/tracker_r1/pose"
CONSUMERS = ("triangulation_kf", "navigator", "auction_coordinator")


@pytest.fixture(scope="module")
def lab_bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    out = tmp_path_factory.mktemp("bundle") / "lab"
    build_bundle(load_scenario("vii-lab"), out, workers=1, progress=False)
    return out


@pytest.fixture
def graph(ros, tmp_path, lab_bundle):
    """r1's pose consumers started by the launcher from a team file with ``mocap_topic``."""
    from dhc_bringup import launcher
    from dhc_bringup import team as team_mod
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump({
        "name": "vrpn", "bundle": str(lab_bundle), "use_fake_hardware": False,
        "robots": [{"name": "r1", "start_pose": [0.0, -1.2, 1.5708], "mocap_topic": TRACKER}]}))
    team = team_mod.load_team(path)
    extra = {"triangulation_kf": {"ideal_fov_deg": 54.18, "mount_tilt_rad": 0.2}}
    specs = [s for s in team_mod.node_specs(team, lab_bundle, tmp_path / "run", extra=extra)
             if s.executable in CONSUMERS]
    assert [s.executable for s in specs] == list(CONSUMERS)
    sup = launcher.Supervisor(specs, tmp_path / "run").start()
    logs = {n.spec.executable: pathlib.Path(n.log_path) for n in sup.nodes}
    try:
        yield sup, (lambda exe: logs[exe].read_text(errors="replace"))
    finally:
        sup.stop()


def test_fake_vrpn_mocap_drives_triangulation_navigation_and_the_auction(ros, graph, lab_bundle):
    from dhc_interfaces.msg import LandmarkEstimateArray, NavigationTask, StereoObservation, TaskStatus
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import ReliabilityPolicy
    from sensor_msgs.msg import Image, JointState
    from std_srvs.srv import Trigger
    sup, log = graph
    logs = lambda: "\n".join(f"--- {e}\n{log(e)}" for e in CONSUMERS)   # noqa: E731
    vrpn = ros.create_publisher(PoseStamped, TRACKER, publisher_qos("best_effort"))
    joints = ros.create_publisher(JointState, "/r1/joint_states", publisher_qos("best_effort"))
    images = [ros.create_publisher(Image, f"/r1/stereo/{s}/image_raw", 5) for s in ("left", "right")]
    ros.create_service(Trigger, "/r1/stereo/capture", lambda req, res: res)
    est, obs, statuses, tasks = [], [], [], []
    ros.create_subscription(LandmarkEstimateArray, "/r1/landmarks/estimates", est.append, 10)
    ros.create_subscription(StereoObservation, "/r1/landmarks/observations", obs.append, 10)
    ros.create_subscription(TaskStatus, "/r1/task_status", statuses.append, 50)
    ros.create_subscription(NavigationTask, "/r1/auction/task", tasks.append, latched())

    def consumers_known():
        # a subscription's endpoint is discovered before its node's name (which rmw learns
        # from the participant's ros_discovery_info, later): until then it is
        # '_NODE_NAME_UNKNOWN_', so wait for the names, not for the count
        names = sorted(s.node_name for s in ros.get_subscriptions_info_by_topic(TRACKER))
        return bool(est) and names == sorted(CONSUMERS)
    assert spin_until(ros, consumers_known, 90), (
        [s.node_name for s in ros.get_subscriptions_info_by_topic(TRACKER)], logs())

    # the remapped subscriptions: the three consumers, best effort, on the tracker topic
    subs = ros.get_subscriptions_info_by_topic(TRACKER)
    assert vrpn.get_subscription_count() == 3
    assert all(s.node_namespace == "/r1" and s.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
               for s in subs)
    assert ros.get_subscriptions_info_by_topic("/r1/mocap/pose") == []

    red = red_position(lab_bundle)
    x, y, pan = red[0] - 0.4, red[1], 0.0

    def stream(frame, px, py):
        vrpn.publish(pose_msg(ros, px, py, frame=frame))
        joints.publish(joint_msg(ros, pan))

    # a pose in a frame that is not taken as the map frame: dropped, warned about, no crash
    def warned():
        stream("odom", 5.0, 5.0)
        return all("dropped" in log(e) and "frame 'odom'" in log(e) for e in CONSUMERS)
    assert spin_until(ros, warned, 30, step_s=0.05), logs()
    assert not any(s.position.x == 5.0 for s in statuses) and not tasks
    assert not sup.poll() and len(sup.alive()) == 3

    # vrpn_mocap's world frame: navigation, the auction and triangulation all get the pose
    def navigating():
        stream("world", x, y)
        return bool(statuses) and statuses[-1].position.x == x and statuses[-1].ready and bool(tasks)
    assert spin_until(ros, navigating, 60, step_s=0.05), logs()
    assert statuses[-1].position.y == y and "auction started" in log("auction_coordinator")

    left, right = render_pair(lab_bundle, x, y, pan)
    for _ in range(8):                           # still for longer than rig_still_window_s
        stream("world", x, y)
        spin_until(ros, lambda: False, 0.05)
    publish_stereo_pair(ros, images, left, right)

    def observed():
        stream("world", x, y)
        return bool(obs)
    assert spin_until(ros, observed, 20, step_s=0.05), logs()
    assert (obs[0].rig_pose.position.x, obs[0].rig_pose.position.y) == pytest.approx((x, y), abs=1e-6)
    assert np.linalg.norm([obs[0].point.x - red[0], obs[0].point.y - red[1], obs[0].point.z - red[2]]) < 0.05
    assert not sup.poll() and len(sup.alive()) == 3
