"""Shared helpers of the dhc ROS 2 nodes."""
import faulthandler
import os
import signal
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

from .pose_frames import DEFAULT_MOCAP_FRAME_IDS, PoseFrameFilter  # noqa: F401
from .qos import IMAGES, LATCHED, RELIABILITIES, RELIABLE, SENSOR, sensor_qos  # noqa: F401

#: Longest the executor shutdown plus the node's on_process_exit may take, s.
TEARDOWN_BOUND_S = 8.0


def declare_parameters(node, specs):
    """Declare parameters from ``{name: (default, "description [unit]")}`` and return their values.

    Returns
    -------
    dict
        ``{name: value}`` after overrides from the command line / params file.
    """
    values = {}
    for name, (default, description) in specs.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=description))
        values[name] = node.get_parameter(name).value
    return values


def diagnostics_status(name, hardware_id, level, message, values):
    """A DiagnosticStatus with ``values`` (dict) as key/value strings."""
    st = DiagnosticStatus()
    st.name, st.hardware_id, st.level, st.message = name, hardware_id, level, message
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st


def lifecycle_autostart(node):
    """Configure and activate a lifecycle node (when its ``autostart`` parameter is true)."""
    from rclpy.lifecycle import TransitionCallbackReturn
    if not node.get_parameter("autostart").value:
        return False
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return False
    return node.trigger_activate() == TransitionCallbackReturn.SUCCESS


class DrainingMultiThreadedExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor whose ``shutdown`` lets its worker threads finish first.

    rclpy's (Jazzy 7.1) ``MultiThreadedExecutor.shutdown`` destroys the executor's guard
    condition (``Executor.shutdown``) *before* it waits for its thread pool; a handler
    still queued there that finds its callback group busy then triggers the destroyed
    guard condition and its task fails with ``InvalidHandle: cannot use Destroyable because
    destruction was requested`` ("The following exception was never retrieved" at exit).
    Draining the pool first removes that race; what is queued still runs.
    """

    def shutdown(self, timeout_sec=None, **kwargs):
        self._executor.shutdown(wait=True)
        return super().shutdown(timeout_sec, **kwargs)


def run_node(factory, args=None, threads=2):
    """Standard ``main()``: init, build the node, spin, shut down cleanly on SIGINT/SIGTERM.

    The order of the shutdown matters and is always the same:

    1. SIGINT or SIGTERM only *requests* the stop (our handler; rclpy's own handler, which
       would invalidate the context under callbacks still running, is not installed);
       the spin loop sees the request within 0.1 s;
    2. the executor is shut down, which waits for every callback still running in its
       worker threads (so no callback can touch a port, publisher or timer after this);
    3. the node's ``on_process_exit()`` runs (e.g. stop the wheels, close the port or the
       bag), with nothing else touching the hardware;
    4. the process ends with ``os._exit`` (0, or 1 after an error) *without* destroying
       its DDS entities: with Fast DDS 2.14 (Jazzy), deleting the participant
       (``rcl_node_fini`` -> ``rmw_fastrtps_shared_cpp::destroy_participant`` ->
       ``DomainParticipant::set_listener``) busy-waits for a discovery callback that is
       itself blocked on a participant mutex, while holding the GIL, when many peers
       leave at the same moment, as a whole team does at the end of a mission (seen in
       gdb; it held dhc-mission and the nodes for minutes). Peers drop the vanished
       participant when its lease expires (Fast DDS default: 20 s).

    Steps 2-3 are bounded: if they have not finished ``TEARDOWN_BOUND_S`` after the
    stop began, ``faulthandler`` writes every thread's stack to stderr (the node's log) and
    ends the process with status 1. SIGUSR1 dumps the stacks at any time (the launcher
    sends it to a node that does not stop, before it kills it). A second signal during
    the clean-up is ignored. Never returns.
    """
    import traceback

    from rclpy.signals import SignalHandlerOptions
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def _request_stop(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    node = executor = None
    status = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor() if threads <= 1 else DrainingMultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    except Exception:
        # Raised while the context is shut down from outside (try_shutdown elsewhere): a
        # clean shutdown; anything raised while the context is still valid is a real error.
        if rclpy.ok():
            traceback.print_exc()
            status = 1
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    faulthandler.dump_traceback_later(TEARDOWN_BOUND_S, exit=True)
    try:
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        shutdown = getattr(node, "on_process_exit", None)
        if shutdown is not None:
            shutdown()
    except Exception:
        traceback.print_exc()
        status = 1
    faulthandler.cancel_dump_traceback_later()
    exit_without_dds_teardown(status)


def exit_without_dds_teardown(status):
    """Flush the logs and end the process now (``os._exit``): no DDS entity is destroyed
    (see :func:`run_node`, step 4), and no interpreter finalizer runs."""
    import logging
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(int(status))
