"""mission_markers over DDS: priors, estimates + 3-sigma ellipsoids, cluster hulls, paths, tasks.

A tiny policy bundle is built (planner_core, ~1 s); the test publishes robot poses,
estimates, a latched transit task and a busy task status, and checks the MarkerArray
geometry against those inputs and the bundle.
"""
import math
import socket

import numpy as np
import pytest

from rosutil import spin_until

SCENARIO = {
    "name": "markers", "units": "m",
    "templates": {"ring": {"kind": "polar_grid", "shape": "semicircle", "r_min": 0.3, "r_max": 0.5, "n_radii": 2,
                           "step_deg": 45, "heading": 90, "camera_height": 0.3}},
    "landmarks": [{"id": i, "mean": [x, y, 0.2], "covariance": 0.01, "name": f"b{i}", "color": c}
                  for i, (x, y), c in zip((3, 1, 7, 2), [(0, 0), (1.5, 0), (0, 3), (1.5, 3)],
                                          ("red", "blue", "green", "yellow"))],
    "sensor": {"camera": {"width": 54, "height": 43, "focal_px": 52.1, "baseline": 0.12}, "pixel_cov": "P_r2"},
    "covariance": {"n_l": 4, "n_a": 2, "n_t": 8, "kappa_l": 6, "kappa_a": 4, "lambda_max": "auto"},
    "dp": {"rho": 0.01, "gamma": 0.9},
    "clustering": {"max_size": 3},
    "team": {"comm_range": 5.0, "step_length": 0.05, "robots": [{"id": "r1", "start": [0.7, 1.5]}]},
}


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle, load_bundle
    out = tmp_path_factory.mktemp("bundle") / "b"
    build_bundle(SCENARIO, out, workers=1, progress=False)
    return out, load_bundle(out)



def _latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _pose(x, y, yaw):
    from geometry_msgs.msg import PoseStamped
    p = PoseStamped()
    p.header.frame_id = "map"
    p.pose.position.x, p.pose.position.y = float(x), float(y)
    p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return p


def _estimates(robot, rows):
    from dhc_interfaces.msg import LandmarkEstimate, LandmarkEstimateArray
    msg = LandmarkEstimateArray()
    msg.robot_id = robot
    for lid, color, mean, cov, n in rows:
        e = LandmarkEstimate()
        e.landmark_id, e.color, e.n_observations = lid, color, n
        e.position.x, e.position.y, e.position.z = mean
        e.covariance = [float(v) for v in np.ravel(cov)]
        msg.estimates.append(e)
    return msg


def _by_key(array):
    return {(m.ns, m.id): m for m in array.markers}


def _rotation(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _cov_of_marker(m, n_sigma=3.0):
    r = _rotation(m.pose.orientation)
    half = np.array([m.scale.x, m.scale.y, m.scale.z]) / (2 * n_sigma)
    return r @ np.diag(half ** 2) @ r.T


def test_markers_show_the_mission(ros, bundle, tmp_path, start_node):
    from dhc_interfaces.msg import NavigationTask, TaskStatus
    from geometry_msgs.msg import PoseStamped
    from dhc_interfaces.msg import LandmarkEstimateArray
    from visualization_msgs.msg import Marker, MarkerArray
    path, b = bundle
    proc = start_node("dhc_visualization", "mission_markers", "/",
                       {"bundle_path": str(path), "robot_names": "['r1', 'r2']", "rate": 5.0,
                        "cluster_padding_m": 0.0, "path_min_step_m": 0.05}, tmp_path)
    got = []
    ros.create_subscription(MarkerArray, "/mission/markers", got.append, _latched())
    pose_pub = {r: ros.create_publisher(PoseStamped, f"/{r}/mocap/pose", 10) for r in ("r1", "r2")}
    est_pub = ros.create_publisher(LandmarkEstimateArray, "/r1/landmarks/estimates", 10)
    task_pub = ros.create_publisher(NavigationTask, "/r1/auction/task", _latched())
    status_pub = ros.create_publisher(TaskStatus, "/r2/task_status", 10)
    assert spin_until(ros, lambda: got, 30), proc.log()

    task = NavigationTask()
    task.sequence, task.mode, task.cluster_id = 4, NavigationTask.MODE_TRANSIT, 1
    task.target.x, task.target.y = 1.2, 2.5
    task_pub.publish(task)
    rot = np.array([[math.cos(0.4), -math.sin(0.4), 0], [math.sin(0.4), math.cos(0.4), 0], [0, 0, 1]])
    cov3 = rot @ np.diag([0.02 ** 2, 0.005 ** 2, 0.01 ** 2]) @ rot.T
    bad_cov = np.full((3, 3), float("nan"))
    est = _estimates("r1", [(3, "red", (0.01, -0.02, 0.21), cov3, 5), (1, "blue", (1.5, 0.0, 0.2), bad_cov, 2),
                            (7, "green", (0.0, 3.0, 0.2), np.eye(3), 0)])
    busy = b.clusters[0]
    status = TaskStatus()
    status.robot_id, status.mode, status.cluster_id, status.entry_index = "r2", NavigationTask.MODE_BUSY, busy.id, 2
    status.waypoint_index = 1
    for k in range(8):                      # r1 drives along x, r2 sits at the cluster
        pose_pub["r1"].publish(_pose(0.1 * k, 1.0, 0.0))
        pose_pub["r2"].publish(_pose(0.5, 0.5, 1.0))
        est_pub.publish(est)
        status_pub.publish(status)
        spin_until(ros, lambda: False, 0.1)

    def complete():                          # the state after the last inputs above
        if not got:
            return False
        keys = _by_key(got[-1])
        if not (("estimate/r1", 3) in keys and ("task", 0) in keys and ("task", 1) in keys
                and ("path", 0) in keys and ("robot", 1) in keys):
            return False
        last = keys[("path", 0)].points[-1]
        start = keys[("task", 0)].points[0]
        return (abs(last.x - 0.7) < 1e-9 and abs(start.x - 0.7) < 1e-9
                and abs(keys[("task", 1)].points[0].x - 0.5) < 1e-9)

    assert spin_until(ros, complete, 15), (proc.log(), sorted(_by_key(got[-1])) if got else None)
    keys = _by_key(got[-1])
    assert all(m.header.frame_id == "map" for m in got[-1].markers)

    # priors: one mean + one 3-sigma ellipsoid per bundle landmark (cov 0.01 I: diameter 6 * 0.1)
    for k, lid in enumerate(b.landmarks.ids):
        mean = b.landmarks.means[k]
        m = keys[("prior_mean", int(lid))]
        assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == pytest.approx(tuple(mean))
        e = keys[("prior_cov", int(lid))]
        assert (e.scale.x, e.scale.y, e.scale.z) == pytest.approx((0.6, 0.6, 0.6))
    # estimate of landmark 3: position, and the ellipsoid reproduces the published covariance
    m = keys[("estimate/r1", 3)]
    assert (m.pose.position.x, m.pose.position.y) == pytest.approx((0.01, -0.02))
    assert m.color.r > 0.8 and m.color.b < 0.5           # red ball
    assert np.allclose(_cov_of_marker(keys[("estimate_cov/r1", 3)]), cov3, atol=1e-12)
    # NaN covariance: the estimate is shown without ellipsoid; n = 0: not shown at all
    assert ("estimate/r1", 1) in keys and ("estimate_cov/r1", 1) not in keys
    assert ("estimate/r1", 7) not in keys
    assert keys[("landmark_label", 3)].text == "3 (5 obs)"
    # clusters: closed hull through the prior means of their landmarks (padding 0)
    for c in b.clusters:
        ring = keys[("cluster", int(c.id))]
        assert ring.type == Marker.LINE_STRIP
        pts = [(p.x, p.y) for p in ring.points]
        assert pts[0] == pts[-1]
        want = {tuple(np.round(b.landmarks.means[b.landmarks.index(i)][:2], 9)) for i in c.landmark_ids}
        assert {tuple(np.round(p, 9)) for p in pts} == want
    # r1 path: the driven points 5 cm apart (min step), ends at the last pose
    path_pts = [(p.x, p.y) for p in keys[("path", 0)].points]
    assert path_pts[0] == pytest.approx((0.0, 1.0)) and path_pts[-1] == pytest.approx((0.7, 1.0))
    assert all(math.dist(a, c) >= 0.05 - 1e-9 for a, c in zip(path_pts, path_pts[1:]))
    # r1 transit task: robot -> target; r2 busy: robot -> trajectory from waypoint 1 on
    line = [(p.x, p.y) for p in keys[("task", 0)].points]
    assert line == [pytest.approx((0.7, 1.0)), pytest.approx((1.2, 2.5))]
    wp = busy.trajectories[2].waypoints
    traj = [(p.x, p.y) for p in keys[("task", 1)].points]
    assert traj[0] == pytest.approx((0.5, 0.5))
    assert np.allclose(traj[1:], wp[1:, :2])
    assert "busy cluster" in keys[("task_label", 1)].text
    # the task ends: its markers are deleted
    status.finished = True
    status_pub.publish(status)
    assert spin_until(ros, lambda: any(m.ns == "task" and m.id == 1 and m.action == Marker.DELETE
                                       for m in got[-1].markers), 10)
    assert proc.alive(), proc.log()
    proc.stop()


def test_without_bundle_and_with_discovery(ros, tmp_path, start_node):
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import Marker, MarkerArray
    proc = start_node("dhc_visualization", "mission_markers", "/",
                       {"bundle_path": str(tmp_path / "no_bundle"), "rate": 5.0}, tmp_path)
    got = []
    ros.create_subscription(MarkerArray, "/mission/markers", got.append, _latched())
    pub = ros.create_publisher(PoseStamped, "/r7/mocap/pose", 10)

    def has_robot():                 # one pose, so whichever sample the timer last saw, it is this one
        pub.publish(_pose(0.4, 0.0, 0.3))
        return got and ("robot", 0) in _by_key(got[-1]) and _by_key(got[-1])[("robot", 0)].action == Marker.ADD

    assert spin_until(ros, has_robot, 30), proc.log()
    arrow = _by_key(got[-1])[("robot", 0)]
    assert (arrow.pose.position.x, arrow.pose.position.y) == pytest.approx((0.4, 0.0))
    assert 2 * math.atan2(arrow.pose.orientation.z, arrow.pose.orientation.w) == pytest.approx(0.3)
    assert "showing estimates, paths and tasks only" in proc.log()
    assert "showing robot r7" in proc.log()
    sub_only = ros.create_subscription(PoseStamped, "/r8/mocap/pose", lambda m: None, 10)   # no publisher
    spin_until(ros, lambda: False, 1.0)
    assert "showing robot r8" not in proc.log()
    ros.destroy_subscription(sub_only)
    proc.stop()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_foxglove_bridge_forwards_markers(ros, tmp_path, start_node):
    pytest.importorskip("foxglove")
    import base64
    import json
    import os
    import struct
    from visualization_msgs.msg import Marker, MarkerArray
    port = _free_port()
    proc = start_node("dhc_visualization", "foxglove_bridge", "/",
                       {"port": port, "topics": "['/mission/markers']"}, tmp_path)
    pub = ros.create_publisher(MarkerArray, "/mission/markers", 10)
    arr = MarkerArray(markers=[Marker(ns="x", id=42)])
    assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 30), proc.log()

    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                  f"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += sock.recv(4096)
    head, buf = buf.split(b"\r\n\r\n", 1)
    assert b" 101 " in head.split(b"\r\n")[0], head

    def frame():
        nonlocal buf
        while True:
            if len(buf) >= 2:
                op, ln = buf[0] & 0x0F, buf[1] & 0x7F
                pos = 2
                if ln == 126:
                    ln, pos = struct.unpack(">H", buf[2:4])[0], 4
                elif ln == 127:
                    ln, pos = struct.unpack(">Q", buf[2:10])[0], 10
                if len(buf) >= pos + ln:
                    data, buf = buf[pos:pos + ln], buf[pos + ln:]
                    return op, data
            buf += sock.recv(65536)

    def send_text(text):
        payload, mask = text.encode(), os.urandom(4)
        n = len(payload)
        hdr = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        sock.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    channel = None
    while channel is None:
        op, data = frame()
        if op == 1:
            doc = json.loads(data)
            if doc.get("op") == "advertise":
                for ch in doc["channels"]:
                    if ch["topic"] == "/mission/markers":
                        channel = ch
    assert channel["encoding"] == "cdr" and channel["schemaName"] == "visualization_msgs/msg/MarkerArray"
    assert channel["schemaEncoding"] == "ros2msg" and "MSG: visualization_msgs/Marker" in channel["schema"]
    send_text(json.dumps({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": channel["id"]}]}))
    for _ in range(20):
        pub.publish(arr)
        spin_until(ros, lambda: False, 0.05)
    while True:
        op, data = frame()
        if op == 2 and data[0] == 1:
            sub_id, _stamp = struct.unpack("<IQ", data[1:13])
            payload = data[13:]
            break
    from rclpy.serialization import deserialize_message
    assert sub_id == 9
    msg = deserialize_message(payload, MarkerArray)
    assert msg.markers[0].ns == "x" and msg.markers[0].id == 42
    sock.close()
    assert proc.stop() == 0, proc.log()
