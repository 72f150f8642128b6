"""dhc_ros_util.run_node: the shutdown order and its bounds, in real node processes."""
import os
import signal
import subprocess
import sys
import textwrap
import time

NODE = """
import sys, threading, time
from rclpy.node import Node
from std_msgs.msg import Float64
from dhc_ros_util import RELIABLE, run_node

MODE = sys.argv[1]

class Slow(Node):
    def __init__(self):
        super().__init__("slow")
        self.busy = threading.Event()
        self.pub = self.create_publisher(Float64, "x", RELIABLE)
        self.create_subscription(Float64, "x", lambda m: None, RELIABLE)
        self.create_timer(0.01, lambda: self.pub.publish(Float64(data=1.0)))
        self.create_timer(0.05, self._slow)
        if MODE == "slow":
            self.teardown_bound_s = 20.0     # e.g. the recorder writing a bag's metadata
        print("ready", flush=True)

    def _slow(self):
        self.busy.set()
        time.sleep(0.3)                      # e.g. a serial transaction with retries
        self.busy.clear()

    def on_process_exit(self):
        print(f"exit hook: callback running={self.busy.is_set()}", flush=True)
        if MODE == "hang":
            time.sleep(60)
        if MODE == "slow":
            time.sleep(11)

run_node(Slow, None, threads=2)
"""


def start(tmp_path, mode):
    script = tmp_path / "node.py"
    script.write_text(textwrap.dedent(NODE))
    proc = subprocess.Popen([sys.executable, str(script), mode], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, env=os.environ.copy())
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_sigint_waits_for_running_callbacks_before_the_exit_hook(ros_domain, tmp_path):
    for _ in range(3):
        proc = start(tmp_path, "ok")
        time.sleep(0.12)                      # let the slow timer fire (it runs 0.3 s of every 0.35 s)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "exit hook: callback running=False" in out
        assert "never retrieved" not in err and "Traceback" not in err


def test_a_hanging_exit_hook_is_ended_with_its_stacks(ros_domain, tmp_path):
    from dhc_ros_util import TEARDOWN_BOUND_S
    proc = start(tmp_path, "hang")
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert TEARDOWN_BOUND_S - 1 < time.monotonic() - t0 < TEARDOWN_BOUND_S + 15
    assert "Timeout" in err and "on_process_exit" in err          # faulthandler names the culprit


def test_a_node_may_extend_its_teardown_bound(ros_domain, tmp_path):
    """A node with ``teardown_bound_s`` 20 s finishes an 11 s exit hook (default bound 8 s)."""
    from dhc_ros_util import TEARDOWN_BOUND_S
    assert TEARDOWN_BOUND_S < 11
    proc = start(tmp_path, "slow")
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert time.monotonic() - t0 >= 11
    assert "exit hook" in out and "Timeout" not in err


def test_sigusr1_dumps_the_stacks_and_the_node_keeps_running(ros_domain, tmp_path):
    proc = start(tmp_path, "ok")
    os.kill(proc.pid, signal.SIGUSR1)
    time.sleep(0.5)
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "run_node" in err
