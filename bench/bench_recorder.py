"""bag_recorder on a loaded machine (issue 16): the fraction of published messages that reach
the bag with today's recorder (single-threaded executor, backlog drained in each callback:
``drain_backlog: true``) against the recorder before (a 2-thread MultiThreadedExecutor taking
one message per subscription per cycle, ``drain_backlog: false``), same run.

Load: 80 topics of PoseStamped (a large team's mocap/pose) at 25 Hz each, 2,000
messages/s, published for ``PUBLISH_S`` by this process, while ``HOGS`` busy-loop
processes compete for the machine's 2 cores (as a 4-robot mission's ~30 processes do).
"""
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))
sys.path.insert(0, str(ROOT / "tests"))            # domain_lease

TOPICS = 80
RATE_HZ = 25.0
PUBLISH_S = 10.0
HOGS = 12


class _OldRecorder:
    """The recorder as it ran before: run_node(BagRecorder, threads=2), no draining."""

    def __init__(self, params, log_dir):
        import signal
        self._signal = signal
        code = ("import sys; from dhc_ros_util import run_node; "
                "from dhc_recorder.bag_recorder_node import BagRecorder; "
                "sys.exit(run_node(BagRecorder, sys.argv, threads=2))")
        args = [sys.executable, "-c", code, "--ros-args", "-r", "__node:=bag_recorder"]
        for k, v in params.items():
            args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
        self.log_path = pathlib.Path(log_dir) / "old_bag_recorder.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def log(self):
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout=60):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, self._signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, self._signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


def _cpu_s(pid):
    """User + system CPU seconds of a process (from /proc)."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _record(tmp, drain):
    """Publish the load into a recorder; returns (published per topic, recorded counts, recorder CPU s)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.highlevel import AnyReader
    from rosutil import NodeProcess, spin_until

    bag = tmp / f"bag_drain_{str(drain).lower()}"
    topics = [f"/r{k}/mocap/pose" for k in range(TOPICS)]
    params = {"output_dir": str(bag), "drain_backlog": drain, "discovery_period_s": 0.2}
    if drain:
        proc = NodeProcess("dhc_recorder", "bag_recorder", "/", params, tmp)
    else:
        proc = _OldRecorder(params, tmp)
    rclpy.init()
    node = rclpy.create_node("recorder_bench")
    hogs = []
    try:
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
        pubs = [node.create_publisher(PoseStamped, t, qos) for t in topics]
        if not spin_until(node, lambda: all(p.get_subscription_count() >= 1 for p in pubs), 60):
            raise RuntimeError(f"the recorder did not subscribe to every topic:\n{proc.log()}")
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(HOGS)]
        cpu0 = _cpu_s(proc.proc.pid)
        msg, sent = PoseStamped(), 0
        msg.header.frame_id = "map"
        t0 = time.monotonic()
        while time.monotonic() - t0 < PUBLISH_S:
            msg.header.stamp = node.get_clock().now().to_msg()
            for p in pubs:
                p.publish(msg)
            sent += 1
            time.sleep(max(0.0, t0 + sent / RATE_HZ - time.monotonic()))
        time.sleep(1.0)                                # the recorder's backlog
        cpu = _cpu_s(proc.proc.pid) - cpu0
    finally:
        for h in hogs:
            h.kill()
            h.wait()
        node.destroy_node()
        rclpy.shutdown()
        code = proc.stop(timeout=60)
    if code != 0:
        raise RuntimeError(f"bag_recorder exited {code}:\n{proc.log()}")
    with AnyReader([bag]) as reader:
        counts = {t: 0 for t in topics}
        for c in reader.connections:
            if c.topic in counts:
                counts[c.topic] += c.msgcount
    return sent, counts, cpu


def bench_recorder_under_load():
    """Recorded fraction of 80 x 25 Hz topics with 12 busy processes on 2 cores: today vs before."""
    from bench_ros import _lease_domain
    lease = _lease_domain()
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="dhc-bench-recorder-"))
    try:
        runs = {}
        for drain in (False, True):
            sent, counts, cpu = _record(tmp, drain)
            fractions = [n / sent for n in counts.values()]
            runs[drain] = {"published_per_topic": sent, "recorded_fraction_min": round(min(fractions), 4),
                           "recorded_fraction_mean": round(sum(fractions) / len(fractions), 4),
                           "recorder_cpu_s": round(cpu, 2)}
    finally:
        lease.release()
    on, off = runs[True], runs[False]
    return {
        "measured": {f"drained_{k}": v for k, v in on.items()},
        "baseline": {f"before_mte_one_per_cycle_{k}": v for k, v in off.items()},
        "ratio": on["recorded_fraction_mean"] / max(off["recorded_fraction_mean"], 1e-9),
        "ratio_meaning": "recorded fraction today / before (2-thread executor, one message per cycle), same load",
        "target": "every published message recorded (fraction 1.0) with the backlog drained",
        "met": on["recorded_fraction_min"] >= 0.999,
    }
