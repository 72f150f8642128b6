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
from .qos import (IMAGES, LATCHED, RELIABILITIES, RELIABLE, SENSOR, SENSOR_BUFFERED, SENSOR_STREAM,  # noqa: F401
                  sensor_qos)

#: Longest the executor shutdown plus the node's on_process_exit may take, s.
TEARDOWN_BOUND_S = 8.0


class ParameterError(ValueError):
    """A node parameter has a value outside its declared range or of the wrong type."""


def parameter_spec(entry):
    """``(default, description, options)`` of one ``PARAMETERS`` entry.

    An entry is ``(default, "description [unit]")`` or ``(default, "description [unit]",
    {"range": (low, high), "dynamic": True})``. ``range`` (numbers only) bounds the value,
    inclusive; ``dynamic`` true means a runtime ``ros2 param set`` is applied by the node,
    otherwise the parameter is read-only after start-up (a set is refused with a reason).
    """
    if len(entry) == 2:
        default, description = entry
        options = {}
    else:
        default, description, options = entry
    unknown = set(options) - {"range", "dynamic"}
    if unknown:
        raise TypeError(f"unknown parameter options {sorted(unknown)}")
    return default, description, options


def parameter_descriptor(name, entry):
    """The ParameterDescriptor of one ``PARAMETERS`` entry (see :func:`parameter_spec`)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange
    default, description, options = parameter_spec(entry)
    dynamic = bool(options.get("dynamic", False))
    d = ParameterDescriptor(name=name, description=description, read_only=not dynamic)
    rng = options.get("range")
    if rng is not None:
        low, high = rng
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise TypeError(f"{name}: a range needs a numeric default, got {default!r}")
        if isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        if not low <= default <= high:
            raise ValueError(f"{name}: default {default!r} outside its range [{low}, {high}]")
        d.additional_constraints = f"range [{low}, {high}]"
    d.additional_constraints = "; ".join(filter(None, [d.additional_constraints,
                                                       "runtime set applied" if dynamic else "read-only"]))
    return d


def declare_parameters(node, specs, apply=None):
    """Declare parameters from a ``PARAMETERS`` table and return their values.

    Each parameter gets a descriptor with its description, its range (``IntegerRange`` /
    ``FloatingPointRange``) and ``read_only`` unless the table marks it ``dynamic`` (see
    :func:`parameter_spec`). A runtime set of a dynamic parameter is first checked by rcl
    (type, range), then passed to ``apply({name: value})``, which re-applies it where the
    node does not read the returned dict at every use; an exception ``apply`` raises
    (ValueError, e.g. a driver's HardwareConfigError) refuses the set with its message.
    Only then is the returned dict updated, so it always holds the values in force.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : dict
        ``{name: (default, "description [unit]"[, options])}``.
    apply : callable, optional
        ``apply(changes)`` with ``changes`` ``{name: new value}`` of dynamic parameters.

    Returns
    -------
    dict
        ``{name: value}`` after overrides from the command line / params file; kept up to
        date by accepted runtime sets.

    Raises
    ------
    ParameterError
        A start-up value (command line, params file) is out of range or of the wrong type.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    values = {}
    for name, entry in specs.items():
        default = parameter_spec(entry)[0]
        descriptor = parameter_descriptor(name, entry)
        try:
            node.declare_parameter(name, default, descriptor)
        except InvalidParameterValueException as exc:
            raise ParameterError(f"{node.get_name()}: parameter {name}: {exc} "
                                 f"({descriptor.additional_constraints}; {descriptor.description})") from None
        except InvalidParameterTypeException as exc:
            raise ParameterError(f"{node.get_name()}: parameter {name}: {exc} "
                                 f"(default {default!r}; {descriptor.description})") from None
        values[name] = node.get_parameter(name).value
    dynamic = {name for name, entry in specs.items() if parameter_spec(entry)[2].get("dynamic")}

    def _on_set(parameters):
        from rcl_interfaces.msg import SetParametersResult
        changes = {p.name: p.value for p in parameters if p.name in specs}
        refused = sorted(set(changes) - dynamic)
        if refused:                      # rcl refuses read-only ones first; never reached in practice
            return SetParametersResult(successful=False, reason=f"read-only parameters: {refused}")
        if not changes:
            return SetParametersResult(successful=True)
        try:
            if apply is not None:
                apply(dict(changes))
        except ValueError as exc:
            node.get_logger().warning(f"parameter set {changes} refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        values.update(changes)
        node.get_logger().info(f"parameters set at run time: {changes}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_on_set)
    return values


#: Topic of every node's diagnostics: absolute, because diagnostic_aggregator and
#: rqt_robot_monitor listen on ``/diagnostics`` only; the robot is in each status name
#: (:func:`diagnostics_name`).
DIAGNOSTICS_TOPIC = "/diagnostics"


def diagnostics_name(node, what):
    """Status name ``<namespace>/<node>: <what>``, e.g. ``r1/create_driver: iRobot Create``.

    The robot (the node's namespace) is part of the name, so the statuses of a team's
    robots stay apart on the shared ``/diagnostics`` topic (the aggregator groups by the
    part before ``:``).
    """
    return f"{node.get_fully_qualified_name().lstrip('/')}: {what}"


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


def run_node(factory, args=None, threads=1):
    """Standard ``main()``: init, build the node, spin, shut down cleanly on SIGINT/SIGTERM.

    One node in its own process: :func:`run_nodes` with one factory (see there), on a
    SingleThreadedExecutor unless ``threads`` > 1. Single-threaded is the default because
    rclpy's (Jazzy) MultiThreadedExecutor, spun with ``spin_once`` as here, stalled a node
    whose timer and subscription share the default (mutually exclusive) callback group:
    a fake Create 3 driven at 20 Hz went silent on its 20 Hz odom for up to 2.4 s (15
    gaps > 0.3 s in 15 s, two thirds of the commands never executed), while a
    SingleThreadedExecutor ran every timer call and command (largest gap 50 ms). No node of
    ours blocks in a callback (service results are polled), so one thread is enough, as in
    a composed robot. Never returns.
    """
    return run_nodes([factory], args, threads)


def run_nodes(factories, args=None, threads=1, events=False):
    """Build several nodes in ONE process and spin them in ONE executor (a composed
    robot, like a ROS 2 component container), shut down cleanly on SIGINT/SIGTERM.

    ``factories`` are called in order (each returns a node; they share the process's
    context, so global ``--ros-args`` such as ``-r __ns:=/r1`` and every
    ``--params-file`` apply to all of them, each node taking its own section of a
    file). ``threads`` <= 1 selects a SingleThreadedExecutor, else a multi-threaded one
    with that many workers; ``events`` selects rclpy's ``EventsExecutor``
    (``rclpy.experimental``: single-threaded, driven by rmw event callbacks instead of a
    wait set rebuilt at every wake-up). Crash isolation is per process: an exception in any node's
    constructor or callback ends the process (status 1) with every node in it.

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

    Steps 2-3 are bounded: if they have not finished ``TEARDOWN_BOUND_S`` (or the node's
    ``teardown_bound_s`` attribute, e.g. the recorder, which writes the bag's metadata
    then) after the stop began, ``faulthandler`` writes every thread's stack to stderr (the node's log) and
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
    nodes = []
    executor = None
    status = 0
    try:
        for factory in factories:
            nodes.append(factory())
        if events:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor() if threads <= 1 else DrainingMultiThreadedExecutor(num_threads=threads)
        for node in nodes:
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
    faulthandler.dump_traceback_later(float(getattr(node, "teardown_bound_s", TEARDOWN_BOUND_S)), exit=True)
    try:
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
    except Exception:
        traceback.print_exc()
        status = 1
    for node in reversed(nodes):          # every node gets its clean-up, whatever another's did
        try:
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
