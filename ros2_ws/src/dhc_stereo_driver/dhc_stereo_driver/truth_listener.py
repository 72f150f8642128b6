"""The fake world's ground truth, received on a thread of its own (fake hardware only).

A fake capture waits until the truth stamped at or after its exposure instant has
arrived (``truth_wait_s``). If the truth came through the driver's own executor, that
wait would need a second executor thread to run the truth callbacks, which forces a
multi-threaded executor on the driver and on every node composed with it. Like tf2's
``TransformListener(spin_thread=True)``, :class:`TruthListener` therefore subscribes
through a hidden helper node (``_<driver>_truth``, same namespace and context, so the
same remappings apply) spun by a single-threaded executor on a daemon thread; the driver
can then wait inside any callback on any executor.
"""
import threading

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


class TruthListener:
    """Subscriptions to the fake world's truth, spun on their own thread.

    Parameters
    ----------
    parent : rclpy.node.Node
        The driver node: its name, namespace and context are used.
    subscriptions : list of tuple
        ``(msg_type, topic, callback, qos)``; topics resolve like the parent's.
    """

    def __init__(self, parent, subscriptions):
        import rclpy
        name = f"_{parent.get_name()}_truth"
        # local arguments win over the process's global ones: a launcher's "-r __node:=..."
        # must not give the helper the driver's name; topic remappings still apply
        self.node = rclpy.create_node(name, namespace=parent.get_namespace(), context=parent.context,
                                      cli_args=["--ros-args", "-r", f"__node:={name}"],
                                      start_parameter_services=False, enable_rosout=False)
        for msg_type, topic, callback, qos in subscriptions:
            self.node.create_subscription(msg_type, topic, callback, qos)
        self.executor = SingleThreadedExecutor(context=parent.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f"{parent.get_name()}_truth", daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass                          # the context was shut down

    def destroy(self, timeout_s=2.0):
        """Stop the thread (within ``timeout_s``) and destroy the helper node."""
        self.executor.shutdown(timeout_sec=timeout_s)
        self._thread.join(timeout_s)
        self.node.destroy_node()
