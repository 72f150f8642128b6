"""foxglove_bridge at the demo's message rate (issue 16): CPU of the bridge process and the
rates a Foxglove client receives, against the same node on a MultiThreadedExecutor (the
bridge before issue 16) in the same run.

Load: the lab demo's two robots, each publishing mocap/pose, fake/base_truth,
fake/pan_truth and odom at 50 Hz and joint_states at 20 Hz (the nodes' default rates),
plus the latched ground truth; ~440 messages/s in all. Each bridge runs 15 s with no
client, then 15 s with one client subscribed to every channel.
"""
import os
import pathlib
import socket
import subprocess
import sys
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))
sys.path.insert(0, str(ROOT / "tests"))            # domain_lease

ROBOTS = ("r1", "r2")
RATES = {"mocap/pose": 50.0, "fake/base_truth": 50.0, "fake/pan_truth": 50.0, "odom": 50.0, "joint_states": 20.0}
PHASE_S = 15.0


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bridge_cmd(port, threads):
    from rosutil import node_executable
    params = ["-p", f"port:={port}", "-p", "discovery_period_s:=0.5"]
    if threads == 1:
        return [str(node_executable("dhc_visualization", "foxglove_bridge")), "--ros-args"] + params
    code = ("import sys; from dhc_ros_util import run_node; "
            "from dhc_visualization.foxglove_bridge_node import FoxgloveBridge; "
            f"sys.exit(run_node(FoxgloveBridge, sys.argv, threads={threads}))")
    return [sys.executable, "-c", code, "--ros-args"] + params


class _Load:
    """The demo's publishers, on their own executor thread."""

    def __init__(self):
        import rclpy
        from dhc_interfaces.msg import LandmarkEstimateArray
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        self.node = rclpy.create_node("bridge_load")
        self.sent = {}
        types = {"mocap/pose": PoseStamped, "fake/base_truth": PoseStamped, "fake/pan_truth": JointState,
                 "odom": Odometry, "joint_states": JointState}
        for r in ROBOTS:
            for suffix, rate in RATES.items():
                topic = f"/{r}/{suffix}"
                pub = self.node.create_publisher(types[suffix], topic, 10)
                msg = types[suffix]()
                if hasattr(msg, "name"):
                    msg.name, msg.position = ["pan_joint"], [0.1]
                self.sent[topic] = 0

                def tick(pub=pub, msg=msg, topic=topic):
                    msg.header.stamp = self.node.get_clock().now().to_msg()
                    pub.publish(msg)
                    self.sent[topic] += 1
                self.node.create_timer(1.0 / rate, tick)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.truth = self.node.create_publisher(LandmarkEstimateArray, "/fake_world/landmarks", latched)
        self.truth.publish(LandmarkEstimateArray())
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()


def _measure(threads, load, tmp):
    import psutil
    from foxglove_ws import FoxgloveClient, HandshakeRefused
    port = _free_port()
    log = open(tmp / f"bridge_{threads}.log", "wb")
    proc = subprocess.Popen(_bridge_cmd(port, threads), stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, env=os.environ.copy())
    try:
        ps = psutil.Process(proc.pid)
        deadline = time.monotonic() + 60
        client = None
        while client is None:
            try:
                client = FoxgloveClient(port)
            except (ConnectionRefusedError, HandshakeRefused):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("bridge did not come up: " + (tmp / f"bridge_{threads}.log").read_text())
                time.sleep(0.2)
        topics = [f"/{r}/{s}" for r in ROBOTS for s in RATES]
        if not client.wait_channels(topics, 60):
            raise RuntimeError(f"channels not advertised: {sorted(set(topics) - set(client.channels))}")
        client.close()
        # phase 1: no client
        c0, t0 = sum(ps.cpu_times()[:2]), time.monotonic()
        time.sleep(PHASE_S)
        idle_cpu = (sum(ps.cpu_times()[:2]) - c0) / (time.monotonic() - t0)
        # phase 2: one client subscribed to every channel
        client = FoxgloveClient(port)
        client.wait_channels(topics, 30)
        client.subscribe(topics)
        import struct
        got = dict.fromkeys(topics, 0)
        window = [0, 0]

        def count(topic, stamp, payload):
            # every load message starts with a std_msgs/Header stamped when it was published
            sec, nsec = struct.unpack_from("<iI", payload, 4)
            if topic in got and window[0] <= sec * 10 ** 9 + nsec < window[1]:
                got[topic] += 1
            return False
        client.poll(2.0, count)                   # settle
        now = load.node.get_clock().now().nanoseconds
        window[:] = [now, now + int(PHASE_S * 1e9)]
        sent0 = dict(load.sent)
        c0, t0 = sum(ps.cpu_times()[:2]), time.monotonic()
        client.poll(PHASE_S, count)
        wall = time.monotonic() - t0
        busy_cpu = (sum(ps.cpu_times()[:2]) - c0) / wall
        sent = {t: (load.sent[t] - sent0[t]) / wall for t in topics}
        client.poll(3.0, count)                   # messages of the window still in flight
        client.close()
        rate = {t: got[t] / PHASE_S for t in topics}
        pose = "/r1/mocap/pose"
        return {"cpu_idle_pct": 100 * idle_cpu, "cpu_client_pct": 100 * busy_cpu,
                "pose_published_hz": sent[pose], "pose_delivered_hz": rate[pose],
                "delivered_hz": sum(rate.values()), "published_hz": sum(sent.values()),
                "delivered_fraction": sum(rate.values()) / max(sum(sent.values()), 1e-9)}
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def bench_foxglove_bridge_demo_load():
    """Bridge CPU and delivered rates at the demo's ~440 messages/s."""
    import tempfile

    import rclpy
    from domain_lease import DomainLease
    lease = DomainLease()
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="dhc-bench-foxglove-"))
    rclpy.init()
    load = None
    try:
        load = _Load()
        ours = _measure(1, load, tmp)
        base = _measure(2, load, tmp)
    finally:
        if load is not None:
            load.close()
        rclpy.shutdown()
        lease.release()
    return {
        "measured": ours,
        "baseline": {"multithreaded_" + k: v for k, v in base.items()},
        "ratio": base["cpu_client_pct"] / max(ours["cpu_client_pct"], 1e-9),
        "ratio_meaning": "bridge CPU with a client: MultiThreadedExecutor (before) / SingleThreadedExecutor (now)",
        "target": "every published message delivered to the client (>= 99 %), well under one core",
        "met": ours["delivered_fraction"] >= 0.99 and ours["cpu_client_pct"] < 50.0,
    }
