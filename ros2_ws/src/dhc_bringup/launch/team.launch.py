"""Launch a whole dhc team on one machine (full ROS 2 Jazzy install, ``ros2 launch``).

    ros2 launch dhc_bringup team.launch.py team_file:=/path/team.yaml run_dir:=/tmp/dhc-run \
        record:=true visualize:=true

Starts exactly what ``dhc_launch --team TEAM --run-dir RUN_DIR`` starts (the fake world
first when the team uses fake hardware, then every robot's nodes), from the same team
file and parameter files (``dhc_bringup.team.node_specs``), each node with the same
``--params-file`` arguments as under the launcher: its package's shipped defaults
(``share/<package>/config/<node>.yaml``), then the team's values
(``RUN_DIR/params/<robot>__<node>.yaml``).
Optionally the bag recorder (``record``), the RViz/Foxglove markers (``visualize``) and
the Foxglove WebSocket bridge (``foxglove``, needs the foxglove-sdk pip package).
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
    "use_fake_hardware": ("", "true/false overrides the team file's use_fake_hardware; empty = team file"),
    "run_dir": ("/tmp/dhc-run", "run directory: params/, fake devices dev/, bags, world_truth.json"),
    "bundle": ("", "policy bundle directory; empty = the team's bundle, else built from its scenario"),
    "robots": ("all", "robots to start: all, none (only the world and the tools) or a comma-separated list"),
    "composition": ("", "node (a process per node) or robot (one process per robot); empty = team file"),
    "record": ("false", "true: also run bag_recorder into RUN_DIR/bag_<time>"),
    "visualize": ("true", "true: also run mission_markers (/mission/markers for RViz / Foxglove)"),
    "foxglove": ("false", "true: also run foxglove_bridge (ws://0.0.0.0:<foxglove_port>)"),
    "foxglove_port": ("8765", "Foxglove WebSocket port"),
}


def team_specs(args):
    """NodeSpecs of the team (world first, robots, then the optional tools).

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
    specs = list(team_mod.node_specs(team, bundle, run_dir))
    choice = args["robots"].strip()
    if choice != "all":
        chosen = set() if choice == "none" else {r.strip() for r in choice.split(",") if r.strip()}
        unknown = chosen - set(team.robot_names)
        if unknown:
            raise ValueError(f"robots: {sorted(unknown)} not in the team file (robots: {team.robot_names})")
        specs = [s for s in specs if s.namespace == "/" or s.namespace.strip("/") in chosen]
    if _flag(args["record"], "record") and not any(s.executable == "bag_recorder" for s in specs):
        from dhc_recorder.launch_spec import RECORDER_NODE, recorder_parameters
        specs.append(team_mod.NodeSpec(RECORDER_NODE[0], RECORDER_NODE[1], RECORDER_NODE[1], "/",
                                       recorder_parameters(run_dir, "bag", timestamp=True,
                                                           robot_names=team.robot_names)))
    if _flag(args["visualize"], "visualize") and not any(s.executable == "mission_markers" for s in specs):
        specs.append(team_mod.NodeSpec("dhc_visualization", "mission_markers", "mission_markers", "/",
                                       {"robot_names": team.robot_names, "bundle_path": str(bundle)}))
    if _flag(args["foxglove"], "foxglove") and not any(s.executable == "foxglove_bridge" for s in specs):
        from dhc_visualization.launch_spec import bridge_parameters
        specs.append(team_mod.NodeSpec("dhc_visualization", "foxglove_bridge", "foxglove_bridge", "/",
                                       bridge_parameters(team.robot_names, team.use_fake_hardware, "0.0.0.0",
                                                         int(args["foxglove_port"]))))
    specs = team_mod.with_mocap_remappings(team, specs)   # tools added here too
    return specs, run_dir


def launch_nodes(specs, run_dir, composition="node"):
    """launch_ros Nodes of NodeSpecs, each with the params file the launcher would write
    (``composition="robot"``: one robot_container per robot, as dhc_launch starts it)."""
    return launch_support.launch_nodes(specs, run_dir, Node, composition)


def _setup(context, *args, **kwargs):
    values = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    specs, run_dir = team_specs(values)
    return [LogInfo(msg=f"dhc team: {len(specs)} nodes, run directory {run_dir}")] + launch_nodes(specs, run_dir, launch_support.composition(values))


def generate_launch_description():
    declared = []
    for name, (default, description) in ARGUMENTS.items():
        if default is None:
            declared.append(DeclareLaunchArgument(name, description=description))
        else:
            declared.append(DeclareLaunchArgument(name, default_value=default, description=description))
    return LaunchDescription(declared + [OpaqueFunction(function=_setup)])
