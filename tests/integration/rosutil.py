"""Helpers of the integration tests: start node executables, spin a test node."""
import os
import pathlib
import signal
import subprocess
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def node_executable(package, executable):
    """Path of an installed node executable (as ros2 run finds it)."""
    from ament_index_python.packages import get_package_prefix
    return pathlib.Path(get_package_prefix(package)) / "lib" / package / executable


class NodeProcess:
    """A node started as its own process, with its output captured to a log file."""

    def __init__(self, package, executable, namespace, params, log_dir):
        self.log_path = pathlib.Path(log_dir) / f"{namespace.strip('/')}_{executable}.log"
        args = [str(node_executable(package, executable)), "--ros-args", "-r", f"__ns:={namespace}"]
        for k, v in params.items():
            if isinstance(v, bool):
                v = "true" if v else "false"
            args += ["-p", f"{k}:={v}"]
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, env=os.environ.copy())

    def alive(self):
        return self.proc.poll() is None

    def log(self):
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout=10.0):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


def spin_until(node, predicate, timeout_s, step_s=0.05):
    """Spin ``node`` until ``predicate()`` is true; returns whether it became true."""
    import rclpy
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=step_s)
        if predicate():
            return True
    return predicate()


def publish_stereo_pair(node, pubs, left, right):
    """Publish BGR arrays ``left``, ``right`` (H, W, 3) as bgr8 Images with one stamp (now)
    on ``pubs`` = (left publisher, right publisher); returns the stamp."""
    import numpy as np
    from sensor_msgs.msg import Image
    stamp = node.get_clock().now().to_msg()
    for pub, img in zip(pubs, (left, right)):
        m = Image()
        m.header.stamp = stamp
        m.height, m.width = img.shape[:2]
        m.encoding, m.step = "bgr8", img.shape[1] * 3
        m.data = np.ascontiguousarray(img).tobytes()
        pub.publish(m)
    return stamp


def publish_rig_state(node, pose_pub, joint_pub, x, y, pan=0.0, joint_name="pan_joint", frame_id="map"):
    """Publish a mocap pose ``(x, y)`` m facing +x in ``frame_id`` and the pan angle (rad), both
    stamped now; returns the stamp (builtin_interfaces/Time)."""
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    now = node.get_clock().now().to_msg()
    p = PoseStamped()
    p.header.stamp = now
    p.header.frame_id = frame_id
    p.pose.position.x, p.pose.position.y = x, y
    p.pose.orientation.w = 1.0
    pose_pub.publish(p)
    j = JointState()
    j.header.stamp = now
    j.name, j.position = [joint_name], [pan]
    joint_pub.publish(j)
    return now


def set_parameter(node, target, name, value, timeout_s=10.0):
    """Set ``name`` to ``value`` on node ``target`` (fully qualified, e.g. ``/r1/create_driver``)
    through its rcl_interfaces/SetParameters service; returns the SetParametersResult."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    client = node.create_client(SetParameters, f"{target}/set_parameters")
    try:
        assert spin_until(node, client.service_is_ready, timeout_s), f"{target}/set_parameters not available"
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        assert spin_until(node, future.done, timeout_s), f"{target}/set_parameters did not answer"
        (result,) = future.result().results
        return result
    finally:
        node.destroy_client(client)


def get_parameter(node, target, name, timeout_s=10.0):
    """The value of ``name`` on node ``target`` through its rcl_interfaces/GetParameters service."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    client = node.create_client(GetParameters, f"{target}/get_parameters")
    try:
        assert spin_until(node, client.service_is_ready, timeout_s), f"{target}/get_parameters not available"
        future = client.call_async(GetParameters.Request(names=[name]))
        assert spin_until(node, future.done, timeout_s), f"{target}/get_parameters did not answer"
        (value,) = future.result().values
        return parameter_value_to_python(value)
    finally:
        node.destroy_client(client)
