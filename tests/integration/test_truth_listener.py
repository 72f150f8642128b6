"""dhc_stereo_driver.truth_listener over DDS: the fake world's truth reaches the driver while
the driver's own executor is blocked (it is never spun here), the helper node is hidden
and keeps its own name under a launcher's ``-r __node:=`` remap, and destroy() stops it."""
import threading
import time

from rosutil import spin_until


def test_truth_arrives_while_the_driver_is_blocked(ros, ros_domain):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context

    from dhc_ros_util import RELIABLE
    from dhc_stereo_driver.truth_listener import TruthListener

    ctx = Context()
    # as the launcher starts a driver process: namespace and node name remapped globally
    rclpy.init(args=["--ros-args", "-r", "__ns:=/r9", "-r", "__node:=stereo_driver"], context=ctx)
    parent = rclpy.create_node("stereo_driver", context=ctx)
    got = threading.Event()
    stamps = []

    def on_truth(msg):
        stamps.append(msg.header.stamp.sec)
        got.set()

    listener = TruthListener(parent, [(PoseStamped, "fake/base_truth", on_truth, RELIABLE)])
    try:
        assert (listener.node.get_name(), listener.node.get_namespace()) == ("_stereo_driver_truth", "/r9")
        assert (parent.get_name(), parent.get_namespace()) == ("stereo_driver", "/r9")
        pub = ros.create_publisher(PoseStamped, "/r9/fake/base_truth", RELIABLE)
        assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 30)
        m = PoseStamped()
        m.header.stamp.sec = 42
        # the driver's thread waits (as a capture waits for the truth at its stamp) and is
        # never spun: only the listener's own thread can deliver the message
        deadline = time.monotonic() + 10.0
        while not got.is_set() and time.monotonic() < deadline:
            pub.publish(m)
            got.wait(0.1)
        assert got.is_set() and stamps[0] == 42
        names = [n for n, ns in ros.get_node_names_and_namespaces() if ns == "/r9"]
        assert "_stereo_driver_truth" in names and "stereo_driver" in names
    finally:
        listener.destroy()
        assert not listener._thread.is_alive()
        parent.destroy_node()
        rclpy.shutdown(context=ctx)
