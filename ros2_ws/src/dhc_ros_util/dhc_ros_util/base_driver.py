"""Lifecycle plumbing shared by the mobile-base driver nodes (create_driver, create3_bridge)."""
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn


class BaseDriverNode(LifecycleNode):
    """A lifecycle node that drives one mobile base object (``self.base``).

    The subclass opens ``self.base`` in ``on_configure`` (an object with
    ``set_velocity(v, w)`` and ``close()``) and lists its periodic work in
    :meth:`timer_specs`. This class:

    * creates those timers once, at the first activation; they idle while the node is
      inactive (cancelling a timer from a transition races the executor: "timer is
      canceled" raised in its thread);
    * sets ``self.active`` (commands are executed only while active);
    * zeroes the wheels on deactivation;
    * closes the base on cleanup, shutdown and process exit (``dhc_ros_util.run_node``).
    """

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self.active = False                     # lifecycle state "active": commands are executed
        self.base = None
        self._timers = []

    def timer_specs(self):
        """``[(period_s, callback), ...]`` of the node's periodic work."""
        return []

    def on_activate(self, state):
        if not self._timers:
            self._timers = [self.create_timer(period, callback) for period, callback in self.timer_specs()]
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state):
        self.active = False
        if self.base is not None:
            self.base.set_velocity(0.0, 0.0)
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_process_exit(self):
        self._close()

    def _close(self):
        if self.base is not None:
            self.base.close()        # zero wheels, then stop, then close the link
            self.base = None
