"""Launch ONE robot of a dhc team on a full ROS 2 Jazzy install (``ros2 launch``).

    ros2 launch dhc_bringup robot.launch.py team_file:=/path/team.yaml robot:=r1 \
        run_dir:=/var/lib/dhc/run bundle:=/var/lib/dhc/bundle \
        create_port:=/dev/serial/by-id/usb-FTDI...-if00-port0 servo_port:=/dev/ttyUSB1 \
        cti_path:=/opt/spinnaker/lib/spinnaker-gentl/Spinnaker_GenTL.cti

The nodes, their names, namespaces and parameters come from the SAME team file and
parameter files as ``dhc_launch`` / ``dhc-mission`` (``dhc_bringup.team.node_specs``);
each node gets the same ``--params-file`` arguments as under the launcher: its
package's shipped defaults (``share/<package>/config/<node>.yaml``), then the file the
launcher writes with the team's values (``RUN_DIR/params/<robot>__<node>.yaml``, which
``dhc-replay`` reads). Hardware
arguments (ports, servo id / baud, camera backend, GenTL producer, serials,
calibration, bias file) override the team's parameters on real hardware and are
ignored in fake-hardware mode, where the ports are the fake world's pty links.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from dhc_bringup import launch_support
from dhc_bringup.launch_support import flag as _flag

#: Launch arguments: name -> (default, description).
ARGUMENTS = {
    "team_file": (None, "team description YAML (dhc_bringup.team)"),
    "robot": (None, "name of this robot in the team file, e.g. r1"),
    "use_fake_hardware": ("", "true/false overrides the team file's use_fake_hardware; empty = team file"),
    "run_dir": ("/tmp/dhc-run", "run directory: params/, fake devices dev/, bags"),
    "bundle": ("", "policy bundle directory; empty = the team's bundle, else built from its scenario"),
    "composition": ("", "node (a process per node) or robot (one process per robot); empty = team file"),
    "record": ("false", "true: also run bag_recorder into RUN_DIR/bag_<robot>_<time>"),
    "with_world": ("false", "fake hardware only: also run the fake world (single-machine runs)"),
    "create_port": ("", "Create serial device (real hardware), e.g. /dev/serial/by-id/..."),
    "servo_port": ("", "Dynamixel bus serial device (real hardware)"),
    "servo_id": ("", "Dynamixel id of the pan servo"),
    "servo_baud": ("", "Dynamixel bus baud rate [bit/s]"),
    "camera_backend": ("", "genicam or opencv"),
    "cti_path": ("", "GenTL producer (.cti) of the cameras (FLIR Spinnaker)"),
    "left_serial": ("", "serial number of the left camera"),
    "right_serial": ("", "serial number of the right camera"),
    "calibration_dir": ("", "stereo calibration directory (left.yaml / right.yaml)"),
    "bias_file": ("", "bias-correction model written by dhc-fit-bias"),
}

#: launch argument -> [(node, parameter, type)] applied on real hardware when non-empty.
HARDWARE_OVERRIDES = {
    "create_port": [("create_driver", "port", str)],
    "servo_port": [("servo_driver", "port", str)],
    "servo_id": [("servo_driver", "servo_id", int)],
    "servo_baud": [("servo_driver", "baud", int)],
    "camera_backend": [("stereo_driver", "backend", str)],
    "cti_path": [("stereo_driver", "cti_path", str)],
    "left_serial": [("stereo_driver", "left_serial", str)],
    "right_serial": [("stereo_driver", "right_serial", str)],
    "calibration_dir": [("stereo_driver", "calibration_dir", str), ("triangulation_kf", "calibration_dir", str)],
    "bias_file": [("triangulation_kf", "bias_file", str)],
}


def robot_specs(args):
    """NodeSpecs of one robot (plus the world / recorder when asked) from the argument values.

    Parameters
    ----------
    args : dict
        ``{argument name: string value}`` (see :data:`ARGUMENTS`).

    Returns
    -------
    (list of dhc_bringup.team.NodeSpec, pathlib.Path run_dir)
    """
    from dhc_bringup import team as team_mod
    team, run_dir, bundle = launch_support.team_bundle_run_dir(args)
    robot = args["robot"]
    if robot not in team.robot_names:
        raise ValueError(f"robot: {robot!r} is not in the team file (robots: {team.robot_names})")
    extra = {}
    if not team.use_fake_hardware:
        for arg, targets in HARDWARE_OVERRIDES.items():
            if args.get(arg):
                for node, param, kind in targets:
                    extra.setdefault(node, {})[param] = kind(args[arg])
    specs = team_mod.node_specs(team, bundle, run_dir, extra=extra)
    keep = [s for s in specs if s.namespace == f"/{robot}"]
    if team.use_fake_hardware and _flag(args["with_world"], "with_world"):
        keep = [s for s in specs if s.namespace == "/"] + keep
    if _flag(args["record"], "record"):
        from dhc_recorder.launch_spec import RECORDER_NODE, recorder_parameters
        keep.append(team_mod.NodeSpec(RECORDER_NODE[0], RECORDER_NODE[1], RECORDER_NODE[1], f"/{robot}",
                                      recorder_parameters(run_dir, f"bag_{robot}", timestamp=True,
                                                          robot_names=[robot])))
    keep = team_mod.with_mocap_remappings(team, keep)   # tools added here too
    return keep, run_dir


def launch_nodes(specs, run_dir, composition="node"):
    """launch_ros Nodes of NodeSpecs, each with the params file the launcher would write
    (``composition="robot"``: one robot_container per robot, as dhc_launch starts it)."""
    return launch_support.launch_nodes(specs, run_dir, Node, composition)


def _setup(context, *args, **kwargs):
    values = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    specs, run_dir = robot_specs(values)
    return [LogInfo(msg=f"dhc robot {values['robot']}: {len(specs)} nodes, run directory {run_dir}")] \
        + launch_nodes(specs, run_dir, launch_support.composition(values))


def generate_launch_description():
    declared = []
    for name, (default, description) in ARGUMENTS.items():
        if default is None:
            declared.append(DeclareLaunchArgument(name, description=description))
        else:
            declared.append(DeclareLaunchArgument(name, default_value=default, description=description))
    return LaunchDescription(declared + [OpaqueFunction(function=_setup)])
