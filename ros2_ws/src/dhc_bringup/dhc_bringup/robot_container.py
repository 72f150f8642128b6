"""``robot_container``: run several nodes of one robot in one process and one executor.

This is what a ROS 2 component container (``rclcpp_components``) does for C++ nodes,
for our Python nodes: the team file's ``composition: robot`` makes the launcher start
one ``robot_container`` per robot instead of one process per node::

    robot_container --node create_driver --node servo_driver ... \\
        --ros-args -r __ns:=/r1 --params-file params/r1__create_driver.yaml ...

Every node is built by its own class (:data:`COMPONENTS`) with its usual name, under the
robot's namespace (the global ``__ns`` remap) and with its own section of the parameter
files (the launcher writes the same ``params/<robot>__<node>.yaml`` files as in
process-per-node mode), so names, namespaces, parameters and topics are the same; the
lifecycle manager, when there is one, runs in the same process and manages the drivers
through their services as before. All nodes share one DDS participant and one
single-threaded executor (:func:`dhc_ros_util.run_nodes`), as ``rclcpp_components``'
``component_container`` does: by default rclpy's ``EventsExecutor``
(``rclpy.experimental``, driven by rmw event callbacks; it does not rebuild a wait set
over every node's entities at each wake-up), ``--executor single`` rclpy's
SingleThreadedExecutor, ``--executor multi --threads N`` a multi-threaded one. A single
thread is enough: every service call between the nodes is asynchronous, and the stereo
driver's fake cameras take the world's truth on a thread of their own
(:mod:`dhc_stereo_driver.truth_listener`), so no callback waits for another callback of
the same executor.

Crash isolation is per process: an exception that escapes one node's constructor or
callback ends the whole container (status 1), so the robot loses all its nodes at once;
the launcher reports the container (``/r1/robot_container``) as dead, as it reports a
dead node in process-per-node mode. Log lines of every node go to the container's log
(``logs/<robot>__robot_container.log``), each tagged with its node's logger name
(``[r1.navigator]``).
"""
import argparse
import importlib
import sys

#: Node executable name -> "module:Class" of its node, for every node a container can hold.
COMPONENTS = {
    "create_driver": "dhc_create_driver.create_driver_node:CreateDriverNode",
    "create3_bridge": "dhc_create3_bridge.create3_bridge_node:Create3BridgeNode",
    "servo_driver": "dhc_servo_driver.servo_driver_node:ServoDriverNode",
    "stereo_driver": "dhc_stereo_driver.stereo_driver_node:StereoDriver",
    "triangulation_kf": "dhc_triangulation.triangulation_kf_node:TriangulationKf",
    "navigator": "dhc_navigation.navigator_node:Navigator",
    "auction_coordinator": "dhc_auction.auction_coordinator_node:AuctionCoordinator",
    "lifecycle_manager": "dhc_lifecycle_manager.lifecycle_manager_node:LifecycleManager",
}
#: Executors a container can spin, and the default (bench_footprint_idle_robot: one idle
#: robot used 41 % of a core with "events", 70 % with "single", 85 % with "multi", 4 threads).
EXECUTORS = ("events", "single", "multi")
DEFAULT_EXECUTOR = "events"
#: Worker threads of ``--executor multi``.
DEFAULT_THREADS = 4


class ContainerError(ValueError):
    """The container's command line names an unknown node or no node."""


def component_class(executable):
    """The node class of ``executable`` (imported).

    Raises
    ------
    ContainerError
        ``executable`` is not in :data:`COMPONENTS`.
    """
    try:
        target = COMPONENTS[executable]
    except KeyError:
        raise ContainerError(f"node {executable!r} cannot run in a robot container "
                             f"(one of {', '.join(sorted(COMPONENTS))})") from None
    module, cls = target.split(":")
    return getattr(importlib.import_module(module), cls)


def parse_args(argv):
    """(our options, the ``--ros-args`` part) of ``argv`` (without the program name)."""
    from rclpy.utilities import remove_ros_args
    p = argparse.ArgumentParser(prog="robot_container", description=__doc__.splitlines()[0])
    p.add_argument("--node", action="append", required=True, dest="nodes",
                   help="node executable to run here (repeatable, in start order)")
    p.add_argument("--executor", choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                   help=f"events: rclpy.experimental.EventsExecutor; single: SingleThreadedExecutor; "
                        f"multi: MultiThreadedExecutor with --threads workers (default {DEFAULT_EXECUTOR})")
    p.add_argument("--threads", type=int, default=DEFAULT_THREADS,
                   help=f"worker threads of --executor multi (default {DEFAULT_THREADS})")
    ours = remove_ros_args(args=["robot_container"] + list(argv))[1:]
    opts = p.parse_args(ours)
    if opts.threads < 1:
        p.error(f"--threads must be >= 1, got {opts.threads}")
    return opts


def main(argv=None):
    from dhc_ros_util import run_nodes
    argv = sys.argv[1:] if argv is None else list(argv)
    opts = parse_args(argv)
    if len(set(opts.nodes)) != len(opts.nodes):
        print(f"robot_container: a node is named twice: {opts.nodes}", file=sys.stderr)
        return 2
    try:
        classes = [component_class(n) for n in opts.nodes]
    except ContainerError as exc:
        print(f"robot_container: {exc}", file=sys.stderr)
        return 2
    threads = opts.threads if opts.executor == "multi" else 1
    return run_nodes(classes, ["robot_container"] + argv, threads=threads, events=opts.executor == "events")


if __name__ == "__main__":
    sys.exit(main())
