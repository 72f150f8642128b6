"""TF and diagnostics of two robots over real DDS: create_driver against the Create pty
simulator and stereo_driver with fake cameras per robot; the test plays motion capture,
the servo's joint_states and the fake world's truth.

Checks that ``/tf`` + ``/tf_static`` carry, for each robot, ``map -> rN/odom ->
rN/base_link -> rN/pan_link -> rN/stereo_{left,right}_optical_frame`` with the numbers of
the rig model (RigPose.from_robot), that the camera_info a capture publishes agrees with
the TF between the optical frames, and that every node's diagnostics arrive on
``/diagnostics`` under robot-qualified names.
"""
import math

import numpy as np
import pytest

from rosutil import spin_until

ROBOTS = {"r1": (0.5, -1.0, 0.3, 0.4), "r2": (-1.5, 2.0, -2.0, -0.7)}   # x m, y m, yaw rad, pan rad
MOUNT = {"mount_height_m": 0.31, "mount_forward_m": 0.04, "mount_tilt_rad": 0.1}
BASELINE_M = 0.12


def _matrix(q):
    from dhc_ros_util.tf import matrix_from_quaternion
    return matrix_from_quaternion(q.x, q.y, q.z, q.w)


def _homogeneous(tf):
    m = np.eye(4)
    m[:3, :3] = _matrix(tf.transform.rotation)
    t = tf.transform.translation
    m[:3, 3] = (t.x, t.y, t.z)
    return m


def _chain(tfs, frames):
    """Homogeneous transform frames[0] -> frames[-1] along the given parent -> child chain."""
    m = np.eye(4)
    for parent, child in zip(frames, frames[1:]):
        m = m @ _homogeneous(tfs[(parent, child)])
    return m


@pytest.fixture
def team_graph(ros, start_node, tmp_path):
    from dhc_hardware.create.simulator import CreateSimulator
    sims = []
    for name, (x, y, yaw, _) in ROBOTS.items():
        sim = CreateSimulator(link_path=str(tmp_path / f"{name}_create"), seed=1, pose=(x, y, yaw))
        sim.start()
        sims.append(sim)
        start_node("dhc_create_driver", "create_driver", f"/{name}",
                   {"port": str(tmp_path / f"{name}_create"), "frame_prefix": f"{name}/"}, tmp_path)
        start_node("dhc_stereo_driver", "stereo_driver", f"/{name}",
                   dict(MOUNT, use_fake_hardware=True, frame_prefix=f"{name}/", ideal_baseline_m=BASELINE_M),
                   tmp_path)
    yield
    for sim in sims:
        sim.stop()


class Player:
    """Publishes mocap/pose, joint_states and the fake truth of every robot at a fixed pose."""

    def __init__(self, ros):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        self.ros = ros
        self.pubs = {n: (ros.create_publisher(PoseStamped, f"/{n}/mocap/pose", 10),
                         ros.create_publisher(JointState, f"/{n}/joint_states", 10),
                         ros.create_publisher(PoseStamped, f"/{n}/fake/base_truth", 10),
                         ros.create_publisher(JointState, f"/{n}/fake/pan_truth", 10)) for n in ROBOTS}
        ros.create_timer(0.05, self.tick)

    def tick(self):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        now = self.ros.get_clock().now().to_msg()
        for name, (x, y, yaw, pan) in ROBOTS.items():
            p = PoseStamped()
            p.header.stamp, p.header.frame_id = now, "map"
            p.pose.position.x, p.pose.position.y = x, y
            p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            j = JointState()
            j.header.stamp = now
            j.name, j.position = ["pan_joint"], [pan]
            mocap, joints, base_truth, pan_truth = self.pubs[name]
            for pub, msg in ((mocap, p), (joints, j), (base_truth, p), (pan_truth, j)):
                pub.publish(msg)


def _collect_tf(ros):
    from tf2_msgs.msg import TFMessage

    from dhc_ros_util.tf import TF_QOS, TF_STATIC_LISTENER_QOS
    tfs, static = {}, {}

    def keep(store):
        def cb(msg):
            for t in msg.transforms:
                store[(t.header.frame_id, t.child_frame_id)] = t
        return cb
    ros.create_subscription(TFMessage, "/tf", keep(tfs), TF_QOS)
    ros.create_subscription(TFMessage, "/tf_static", keep(static), TF_STATIC_LISTENER_QOS)
    return tfs, static


def _frames(name):
    return ["map", f"{name}/odom", f"{name}/base_link", f"{name}/pan_link"]


def test_two_robots_publish_their_trees_and_diagnostics(ros, team_graph):
    from diagnostic_msgs.msg import DiagnosticArray

    from dhc_hardware.vision.rig import RigMount, RigPose
    tfs, static = _collect_tf(ros)
    diag_names = set()
    ros.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diag_names.update(s.name for s in m.status), 10)
    Player(ros)
    wanted_dynamic = [(a, b) for n in ROBOTS for a, b in zip(_frames(n), _frames(n)[1:])]
    wanted_static = [(f"{n}/pan_link", f"{n}/stereo_{s}_optical_frame") for n in ROBOTS for s in ("left", "right")]
    assert spin_until(ros, lambda: all(k in tfs for k in wanted_dynamic) and all(k in static for k in wanted_static),
                      120), (sorted(tfs), sorted(static))
    # no frame of one robot is in the other's tree, and the static ones are only on /tf_static
    assert not any(k in tfs for k in wanted_static)
    assert {c for _, c in list(tfs) + list(static)} >= {f"{n}/{f}" for n in ROBOTS
                                                       for f in ("odom", "base_link", "pan_link")}

    def settled():                                     # map -> base_link = the mocap pose, once matched
        merged = {**tfs, **static}
        return all(np.allclose(_chain(merged, _frames(n)[:3])[:2, 3], ROBOTS[n][:2], atol=2e-3) for n in ROBOTS)
    assert spin_until(ros, settled, 30)
    mount = RigMount(height=MOUNT["mount_height_m"], forward_offset=MOUNT["mount_forward_m"],
                     tilt=MOUNT["mount_tilt_rad"])
    merged = {**tfs, **static}
    for name, (x, y, yaw, pan) in ROBOTS.items():
        base = _chain(merged, _frames(name)[:3])
        assert base[:3, 3] == pytest.approx([x, y, 0.0], abs=2e-3)          # map -> base_link = mocap
        assert math.atan2(base[1, 0], base[0, 0]) == pytest.approx(yaw, abs=2e-3)
        rig = RigPose.from_robot(x, y, yaw, pan, mount)
        centres = rig.camera_centres(BASELINE_M)
        for side, centre in (("left", centres[0]), ("right", centres[1])):
            m = _chain(merged, _frames(name) + [f"{name}/stereo_{side}_optical_frame"])
            assert m[:3, 3] == pytest.approx(centre, abs=3e-3)
            np.testing.assert_allclose(m[:3, :3], rig.rotation, atol=3e-3)
    # diagnostics: one absolute topic, the robot in every status name
    wanted = {f"{n}/{what}" for n in ROBOTS for what in ("create_driver: iRobot Create",
                                                          "stereo_driver: stereo cameras")}
    assert spin_until(ros, lambda: wanted <= diag_names, 30), sorted(diag_names)
    assert ros.count_publishers("/r1/diagnostics") == 0 and ros.count_publishers("/diagnostics") == 4


def test_camera_info_agrees_with_the_optical_frames(ros, team_graph):
    from dhc_interfaces.msg import LandmarkEstimate, LandmarkEstimateArray
    from sensor_msgs.msg import CameraInfo, Image
    from std_srvs.srv import Trigger

    from dhc_ros_util import LATCHED
    tfs, static = _collect_tf(ros)
    infos, images = {}, {}
    for side in ("left", "right"):
        ros.create_subscription(CameraInfo, f"/r1/stereo/{side}/camera_info",
                                lambda m, s=side: infos.__setitem__(s, m), 5)
        ros.create_subscription(Image, f"/r1/stereo/{side}/image_raw", lambda m, s=side: images.__setitem__(s, m), 5)
    world = ros.create_publisher(LandmarkEstimateArray, "/fake_world/landmarks", LATCHED)
    ball = LandmarkEstimate(landmark_id=0, color="green")
    ball.position.x, ball.position.y, ball.position.z = 1.5, -0.5, 0.3
    world.publish(LandmarkEstimateArray(estimates=[ball]))
    Player(ros)
    client = ros.create_client(Trigger, "/r1/stereo/capture")
    assert spin_until(ros, client.service_is_ready, 120)
    keys = [("r1/pan_link", "r1/stereo_left_optical_frame"), ("r1/pan_link", "r1/stereo_right_optical_frame")]
    assert spin_until(ros, lambda: all(k in static for k in keys), 30), sorted(static)
    deadline_ok = False
    for _ in range(20):                                  # the node waits for image subscribers and truth
        fut = client.call_async(Trigger.Request())
        assert spin_until(ros, fut.done, 30)
        if fut.result().success:
            deadline_ok = True
            break
        spin_until(ros, lambda: False, 0.5)
    assert deadline_ok, fut.result().message
    assert spin_until(ros, lambda: len(infos) == 2 and len(images) == 2, 20)
    left, right = infos["left"], infos["right"]
    assert left.header.frame_id == images["left"].header.frame_id == "r1/stereo_left_optical_frame"
    assert right.header.frame_id == images["right"].header.frame_id == "r1/stereo_right_optical_frame"
    p_r = np.array(right.p).reshape(3, 4)
    baseline = -p_r[0, 3] / p_r[0, 0]
    assert baseline == pytest.approx(BASELINE_M, rel=1e-9)
    r_l, r_r = np.array(left.r).reshape(3, 3), np.array(right.r).reshape(3, 3)
    m_left, m_right = (_homogeneous(static[k]) for k in keys)
    left_to_right = np.linalg.inv(m_left) @ m_right                     # right optical frame in the left one
    np.testing.assert_allclose(left_to_right[:3, 3], r_l.T @ [baseline, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(left_to_right[:3, :3], r_l.T @ r_r, atol=1e-9)
    # a point in the left optical frame projects where the camera_info P matrices say
    point_left = np.array([0.05, -0.02, 1.3, 1.0])
    point_right = np.linalg.inv(left_to_right) @ point_left
    p_l = np.array(left.p).reshape(3, 4)
    u_l = p_l @ np.r_[r_l @ point_left[:3], 1.0]
    u_r = p_r @ np.r_[r_l @ point_left[:3], 1.0]                        # rectified: both in the left's R
    u_r_own = p_r[:, :3] @ (r_r @ point_right[:3])                      # the right camera's own frame
    assert u_r[0] / u_r[2] == pytest.approx(u_r_own[0] / u_r_own[2], abs=1e-9)
    assert u_l[1] / u_l[2] == pytest.approx(u_r[1] / u_r[2], abs=1e-9)  # rectified: same row
