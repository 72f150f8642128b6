"""Team description files and the node specifications derived from them.

A team file (YAML) names the scenario or bundle, the robots with their start poses and
per-robot overrides, ``use_fake_hardware`` and the parameter files. Both our launcher
(:mod:`dhc_bringup.launcher`) and the ROS launch files of full installs call
:func:`node_specs` so they start exactly the same nodes with the same parameters.

Example::

    name: lab-fake
    scenario: vii-lab              # shipped scenario name or a path, or
    # bundle: bundles/lab          # a prebuilt policy bundle directory
    use_fake_hardware: true
    parameters: [robot.yaml]       # node parameter files, relative to this file or
                                   # dhc_bringup's share/config
    robots:
      - name: r1
        start_pose: [0.0, -1.2, 1.5708]   # x [m], y [m], yaw [rad] in the map frame
        base: create2                     # create2 (default) | create1 | create3
        mocap_topic: /vrpn_mocap/r1/pose  # optional: the robot's motion-capture pose topic
        parameters:                       # per-node overrides
          triangulation_kf: {pixel_covariance: P_r1}

``composition`` chooses how a robot's nodes are run: ``node`` (default) starts each node
as its own process; ``robot`` runs all the nodes of one robot (its lifecycle manager
included) in one process and one executor, like a ROS 2 component container
(:mod:`dhc_bringup.robot_container`), with the same node names, namespaces, parameters and
topics. The fake world, the recorder and the visualization nodes stay processes of their own.

The robot base selects the driver node: ``create2`` and ``create1`` run ``create_driver``
(serial Open Interface; its ``model`` parameter is set from the base), ``create3`` (also a
TurtleBot 4) runs ``create3_bridge`` in its place, which talks to the robot's own ROS 2
topics. The rest of the robot's nodes are the same for every base.

``mocap_topic`` (optional, per robot) names the absolute topic that carries the robot's
motion-capture pose (geometry_msgs/PoseStamped), e.g. vrpn_mocap's
``/vrpn_mocap/<tracker>/pose``. Every node of the team then gets the remapping
``/<robot>/mocap/pose:=<mocap_topic>`` (:attr:`NodeSpec.remappings`), so triangulation,
navigation, the auction and the markers read the mocap system's topic, and in
fake-hardware runs the fake world publishes there. The bag recorder is not remapped: it
records the tracker topic under its own name (replay it with
``dhc-replay --pose /vrpn_mocap/<tracker>/pose``). Without the key the pose topic is
``/<robot>/mocap/pose``.
"""
import copy
import dataclasses
import math
import os
import pathlib
import re

import yaml

#: Robot bases a team file may name, and the driver node each one runs.
BASES = ("create2", "create1", "create3")
DEFAULT_BASE = "create2"
BASE_NODES = {"create2": ("dhc_create_driver", "create_driver"),
              "create1": ("dhc_create_driver", "create_driver"),
              "create3": ("dhc_create3_bridge", "create3_bridge")}
#: (package, executable) of every per-robot node, in start order; the first (the base
#: driver) is replaced by the robot's base node (:data:`BASE_NODES`).
ROBOT_NODES = (
    ("dhc_create_driver", "create_driver"),
    ("dhc_servo_driver", "servo_driver"),
    ("dhc_stereo_driver", "stereo_driver"),
    ("dhc_triangulation", "triangulation_kf"),
    ("dhc_navigation", "navigator"),
    ("dhc_auction", "auction_coordinator"),
)
#: The fake world node, started once per team when use_fake_hardware is true.
WORLD_NODE = ("dhc_fake_world", "fake_world")
#: Per-robot lifecycle manager (team file ``lifecycle_manager: true``), and the lifecycle
#: nodes it then brings up in this order (their own ``autostart`` is turned off).
LIFECYCLE_MANAGER = ("dhc_lifecycle_manager", "lifecycle_manager")
MANAGED_NODES = ("create_driver", "servo_driver")
#: Nodes that publish a robot's frames (README.md "Frames"): their ``frame_prefix``
#: defaults to ``<robot>/`` so every robot's tree is its own (``r1/odom``, ``r1/base_link``,
#: ...); a parameter file or the robot's overrides may set another prefix.
FRAME_NODES = ("create_driver", "create3_bridge", "stereo_driver")

_TOP_KEYS = {"name", "scenario", "bundle", "use_fake_hardware", "parameters", "robots",
             "comm_range_m", "fake_world", "ros_domain_id", "record", "lifecycle_manager", "foxglove",
             "composition"}
#: Team file ``composition``: one process per node, or one process per robot.
COMPOSITIONS = ("node", "robot")
DEFAULT_COMPOSITION = "node"
_ROBOT_KEYS = {"name", "start_pose", "parameters", "base", "mocap_topic"}
#: A fully qualified ROS topic name: /token/token..., tokens of [A-Za-z0-9_] not starting with a digit.
_TOPIC_RE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class TeamFileError(ValueError):
    """A team description is invalid; the message names the field."""

    def __init__(self, field, message):
        self.field = field
        super().__init__(f"{field}: {message}")


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """One robot of the team."""

    name: str
    start_pose: tuple          # (x m, y m, yaw rad)
    parameters: dict           # node name -> {param: value}
    base: str = DEFAULT_BASE   # one of BASES
    base_given: bool = False   # the team file named the base (else the default)
    mocap_topic: str | None = None   # absolute pose topic; None = /<name>/mocap/pose

    @property
    def base_node(self):
        """(package, executable) of this robot's base driver node."""
        return BASE_NODES[self.base]

    def robot_nodes(self):
        """(package, executable) of this robot's nodes, in start order."""
        return (self.base_node,) + ROBOT_NODES[1:]


@dataclasses.dataclass(frozen=True)
class TeamSpec:
    """A validated team description."""

    path: pathlib.Path
    name: str
    scenario: str | None
    bundle: pathlib.Path | None
    use_fake_hardware: bool
    parameter_files: tuple     # resolved paths
    robots: tuple              # RobotSpec
    comm_range_m: float | None
    fake_world: dict
    ros_domain_id: int | None
    record: bool = False
    lifecycle_manager: bool = False
    foxglove: dict | None = None   # {"host", "port"} of foxglove_bridge, None = off
    composition: str = DEFAULT_COMPOSITION   # one of COMPOSITIONS

    @property
    def robot_names(self):
        return [r.name for r in self.robots]


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """How to start one node: what ``ros2 run`` / launch_ros.actions.Node would need."""

    package: str
    executable: str
    name: str
    namespace: str
    parameters: dict           # flat {param: value}
    remappings: tuple = ()     # ((from, to), ...) topic remappings (-r from:=to)


def _share_config_dir():
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory("dhc_bringup")) / "config"
    except Exception:  # not installed (unit tests from source): use the source tree
        return pathlib.Path(__file__).resolve().parents[1] / "config"


def _resolve(base, value, field, must_exist=True):
    p = pathlib.Path(os.path.expandvars(os.path.expanduser(str(value))))
    candidates = [p] if p.is_absolute() else [base / p, _share_config_dir() / p]
    for c in candidates:
        if c.exists() or not must_exist:
            return c.resolve() if c.exists() else c
    raise TeamFileError(field, f"file not found: {value} (looked in {', '.join(map(str, candidates))})")


def load_team(path):
    """Read and validate a team description file.

    Raises
    ------
    TeamFileError
        Naming the first invalid field.
    """
    path = pathlib.Path(path).resolve()
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise TeamFileError("team", f"cannot read {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise TeamFileError("team", f"invalid YAML in {path}: {exc}") from None
    if not isinstance(doc, dict):
        raise TeamFileError("team", "must be a mapping")
    unknown = set(doc) - _TOP_KEYS
    if unknown:
        raise TeamFileError(sorted(unknown)[0], "unknown key")
    base = path.parent
    scenario = doc.get("scenario")
    bundle = doc.get("bundle")
    if (scenario is None) == (bundle is None):
        raise TeamFileError("scenario", "give exactly one of 'scenario' or 'bundle'")
    if bundle is not None:
        bundle = _resolve(base, bundle, "bundle", must_exist=False)
    if scenario is not None:
        if not isinstance(scenario, str):
            raise TeamFileError("scenario", "must be a scenario name or path")
        if scenario.endswith((".yaml", ".yml")):
            scenario = str(_resolve(base, scenario, "scenario"))
    fake = doc.get("use_fake_hardware", True)
    if not isinstance(fake, bool):
        raise TeamFileError("use_fake_hardware", "must be true or false")
    pfiles = doc.get("parameters", [])
    if isinstance(pfiles, str):
        pfiles = [pfiles]
    if not isinstance(pfiles, list):
        raise TeamFileError("parameters", "must be a list of parameter files")
    pfiles = tuple(_resolve(base, f, f"parameters[{i}]") for i, f in enumerate(pfiles))
    file_model = None
    for i, f in enumerate(pfiles):
        file_model = _load_parameter_file(f, f"parameters[{i}]").get("create_driver", {}).get("model", file_model)
    comm = doc.get("comm_range_m")
    if comm is not None and not (isinstance(comm, (int, float)) and comm > 0 and math.isfinite(comm)):
        raise TeamFileError("comm_range_m", "must be a positive number of metres")
    dom = doc.get("ros_domain_id")
    if dom is not None and not (isinstance(dom, int) and 0 <= dom <= 101):
        raise TeamFileError("ros_domain_id", "must be an integer in 0..101")
    record = doc.get("record", False)
    if not isinstance(record, bool):
        raise TeamFileError("record", "must be true or false")
    foxglove = _foxglove_key(doc.get("foxglove", False))
    managed = doc.get("lifecycle_manager", False)
    if not isinstance(managed, bool):
        raise TeamFileError("lifecycle_manager", "must be true or false")
    composition = doc.get("composition", DEFAULT_COMPOSITION)
    if composition not in COMPOSITIONS:
        raise TeamFileError("composition", f"must be one of {', '.join(COMPOSITIONS)}, got {composition!r}")
    fw = doc.get("fake_world", {}) or {}
    if not isinstance(fw, dict):
        raise TeamFileError("fake_world", "must be a mapping of fake_world parameters")
    robots_doc = doc.get("robots")
    if not isinstance(robots_doc, list) or not robots_doc:
        raise TeamFileError("robots", "must be a non-empty list")
    robots, seen = [], set()
    for i, r in enumerate(robots_doc):
        field = f"robots[{i}]"
        if not isinstance(r, dict):
            raise TeamFileError(field, "must be a mapping")
        unknown = set(r) - _ROBOT_KEYS
        if unknown:
            raise TeamFileError(f"{field}.{sorted(unknown)[0]}", "unknown key")
        name = r.get("name")
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise TeamFileError(f"{field}.name", "must be a ROS name like 'r1'")
        if name in seen:
            raise TeamFileError(f"{field}.name", f"duplicate robot name {name!r}")
        seen.add(name)
        pose = r.get("start_pose")
        if (not isinstance(pose, list) or len(pose) != 3
                or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in pose)):
            raise TeamFileError(f"{field}.start_pose", "must be [x m, y m, yaw rad] (finite numbers)")
        params = r.get("parameters", {}) or {}
        if not isinstance(params, dict) or not all(isinstance(v, dict) for v in params.values()):
            raise TeamFileError(f"{field}.parameters", "must map node names to parameter mappings")
        base = r.get("base", DEFAULT_BASE)
        if base not in BASES:
            raise TeamFileError(f"{field}.base", f"must be one of {', '.join(BASES)}, got {base!r}")
        valid_nodes = {exe for _, exe in ROBOT_NODES} | {LIFECYCLE_MANAGER[1], BASE_NODES["create3"][1]}
        for node in params:
            if node not in valid_nodes:
                raise TeamFileError(f"{field}.parameters.{node}", f"unknown node (one of {sorted(valid_nodes)})")
        other = "create_driver" if base == "create3" else "create3_bridge"
        if other in params:
            raise TeamFileError(f"{field}.parameters.{other}",
                                f"a base: {base} robot runs {BASE_NODES[base][1]}, not {other}")
        model = params.get("create_driver", {}).get("model", file_model)
        if model == "create3":
            raise TeamFileError(f"{field}.parameters.create_driver.model" if "model" in params.get(
                "create_driver", {}) else "parameters", "a Create 3 has no serial Open Interface: give the robot "
                "'base: create3' (create3_bridge) instead of create_driver model create3")
        own_model = params.get("create_driver", {}).get("model")   # a shared file's model yields to base
        if base != "create3" and "base" in r and own_model is not None and own_model != base:
            raise TeamFileError(f"{field}.base", f"base {base} conflicts with create_driver.model {own_model}")
        if "base" not in r and model in ("create1", "create2"):
            base = model                     # old team files: the model parameter names the base
        mocap = r.get("mocap_topic")
        if mocap is not None:
            if not isinstance(mocap, str) or not _TOPIC_RE.match(mocap) or "__" in mocap:
                raise TeamFileError(f"{field}.mocap_topic", "must be an absolute topic name such as "
                                    f"/vrpn_mocap/{name}/pose, got {mocap!r}")
            clash = [o.name for o in robots if o.mocap_topic == mocap]
            if clash:
                raise TeamFileError(f"{field}.mocap_topic", f"{mocap} is already robot {clash[0]}'s mocap_topic")
        robots.append(RobotSpec(name, tuple(float(v) for v in pose), copy.deepcopy(params), base,
                                "base" in r, mocap))
    return TeamSpec(path=path, name=str(doc.get("name", path.stem)), scenario=scenario,
                    bundle=bundle, use_fake_hardware=fake, parameter_files=pfiles,
                    robots=tuple(robots), comm_range_m=None if comm is None else float(comm),
                    fake_world=copy.deepcopy(fw), ros_domain_id=dom, record=record,
                    lifecycle_manager=managed, foxglove=foxglove, composition=composition)


def _foxglove_key(value):
    """Team file ``foxglove``: false (default), true (127.0.0.1:8765) or {host, port}."""
    if value is False or value is None:
        return None
    if value is True:
        value = {}
    if not isinstance(value, dict) or set(value) - {"host", "port"}:
        raise TeamFileError("foxglove", "must be true, false or a mapping with host and/or port")
    host, port = value.get("host", "127.0.0.1"), value.get("port", 8765)
    if not isinstance(host, str) or not host:
        raise TeamFileError("foxglove.host", "must be an address such as 127.0.0.1 or 0.0.0.0")
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise TeamFileError("foxglove.port", "must be a port number 0..65535 (0 = any free port)")
    return {"host": host, "port": port}


def _load_parameter_file(path, field):
    """A team parameter file as ``{node name: {param: value}}``.

    Two layouts are accepted: a ROS 2 params file (``/**/<node>:`` or ``<node>:``, then
    ``ros__parameters:``, as the shipped ``robot.yaml``; it can then also be given to
    ``--params-file`` directly), or the older plain ``<node>: {param: value}`` mapping.
    A key naming one namespace (``/r1/navigator``) belongs in a robot's ``parameters``
    in the team file and is refused here, as is a bare ``/**`` (every node).
    """
    try:
        doc = yaml.safe_load(pathlib.Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise TeamFileError(field, f"cannot read parameter file {path}: {exc}") from None
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise TeamFileError(field, f"{path}: must map node names to parameter mappings")
    out = {}
    for key, value in doc.items():
        key = str(key)
        node = key[len("/**/"):] if key.startswith("/**/") else key.lstrip("/")
        if not _NAME_RE.match(node):
            raise TeamFileError(f"{field}.{key}", f"{path}: expected a node name, '/**/<node>' or "
                                                  f"'<node>' (shared by every robot)")
        if "ros__parameters" in value:
            extra = sorted(set(value) - {"ros__parameters"})
            if extra or not isinstance(value["ros__parameters"], dict):
                raise TeamFileError(f"{field}.{key}", f"{path}: only a 'ros__parameters' mapping may follow "
                                                      f"the node name, got {extra or value['ros__parameters']!r}")
            value = value["ros__parameters"]
        out.setdefault(node, {}).update(value)
    return out


def node_specs(team, bundle_path, run_dir, extra=None):
    """Every node of the team, with its namespace and merged parameters.

    Parameters are merged in this order (later wins): the robot's frame prefix
    (``frame_prefix: <robot>/`` of the :data:`FRAME_NODES`), the team's parameter files,
    the per-robot overrides, then what the mission itself decides (bundle path, robot
    id, start pose, teammates, fake-hardware ports under ``run_dir``), then ``extra``.

    Parameters
    ----------
    team : TeamSpec
    bundle_path : path-like
        Policy bundle every robot loads.
    run_dir : path-like
        Run directory; fake-hardware device links live in ``run_dir/dev``.
    extra : dict, optional
        ``{node_name: {param: value}}`` applied to every robot last.

    Returns
    -------
    list of NodeSpec
        The bag recorder first (when the team records), then the world node (fake
        hardware only), then each robot's nodes (with ``lifecycle_manager: true``, the
        robot's lifecycle manager last, and its drivers with ``autostart: false``).
    """
    run_dir = pathlib.Path(run_dir).resolve()
    files = [_load_parameter_file(f, f"parameters[{i}]") for i, f in enumerate(team.parameter_files)]
    names = team.robot_names
    specs = []
    if team.record:
        from dhc_recorder.launch_spec import recorder_parameters
        specs.append(NodeSpec("dhc_recorder", "bag_recorder", "bag_recorder", "/",
                              recorder_parameters(run_dir, robot_names=names)))
    if team.use_fake_hardware:
        wparams = {}
        for f in files:
            wparams.update(f.get("fake_world", {}))
        wparams.update(team.fake_world)
        wparams.update({
            "bundle_path": str(bundle_path),
            "robot_names": names,
            "start_poses": [v for r in team.robots for v in r.start_pose],
            "device_dir": str(run_dir / "dev"),
            "truth_path": str(run_dir / "world_truth.json"),
        })
        if any(r.base != DEFAULT_BASE or r.base_given for r in team.robots):
            wparams["robot_models"] = ["" if r.base == "create3" else r.base for r in team.robots]
            wparams["create3_namespaces"] = [create3_namespace(team, files, r) if r.base == "create3" else ""
                                             for r in team.robots]
        specs.append(NodeSpec(WORLD_NODE[0], WORLD_NODE[1], WORLD_NODE[1], "/", wparams))
    for robot in team.robots:
        robot_nodes = robot.robot_nodes() + ((LIFECYCLE_MANAGER,) if team.lifecycle_manager else ())
        managed = tuple(robot.base_node[1] if n == "create_driver" else n for n in MANAGED_NODES)
        for package, exe in robot_nodes:
            params = {"frame_prefix": f"{robot.name}/"} if exe in FRAME_NODES else {}
            for f in files:
                params.update(copy.deepcopy(f.get(exe, {})))
            params.update(copy.deepcopy(robot.parameters.get(exe, {})))
            params.update(_mission_parameters(team, robot, exe, bundle_path, run_dir, names))
            if extra and exe in extra:
                params.update(extra[exe])
            if team.lifecycle_manager and exe in managed:
                params["autostart"] = False
            if exe == LIFECYCLE_MANAGER[1]:
                params.setdefault("node_names", list(managed))
            specs.append(NodeSpec(package, exe, exe, f"/{robot.name}", params))
        _check_cmd_vel_types(robot, specs[-len(robot_nodes):])
    if team.foxglove is not None:
        from dhc_visualization.launch_spec import bridge_parameters
        specs.append(NodeSpec("dhc_visualization", "mission_markers", "mission_markers", "/",
                              {"robot_names": names, "bundle_path": str(bundle_path)}))
        specs.append(NodeSpec("dhc_visualization", "foxglove_bridge", "foxglove_bridge", "/",
                              bridge_parameters(names, team.use_fake_hardware, **team.foxglove)))
    return with_mocap_remappings(team, specs)


#: The node that gets no mocap remapping (:func:`with_mocap_remappings`).
NOT_REMAPPED = "bag_recorder"


def mocap_remappings(team):
    """``((/<robot>/mocap/pose, mocap_topic), ...)`` of the robots with a ``mocap_topic``."""
    return tuple((f"/{r.name}/mocap/pose", r.mocap_topic) for r in team.robots if r.mocap_topic)


def with_mocap_remappings(team, specs):
    """``specs`` with the team's mocap remappings (:func:`mocap_remappings`) added to every node.

    An absolute rule ``/r1/mocap/pose:=/vrpn_mocap/r1/pose`` matches the node's topic
    whatever its namespace (rcl matches the fully expanded name), so it is given to every
    node: r1's own nodes (relative ``mocap/pose``), the world-level tools that read
    ``/r1/mocap/pose``, and the fake world that publishes it. The bag recorder is the
    exception: it records the graph's real topic names (the discovered tracker topic), so a
    remapped ``/r1/mocap/pose`` would record the same messages twice under two names.
    """
    rules = mocap_remappings(team)
    if not rules:
        return list(specs)
    return [s if s.executable == NOT_REMAPPED else
            dataclasses.replace(s, remappings=tuple(s.remappings) + tuple(r for r in rules if r not in s.remappings))
            for s in specs]


#: (package, executable) of the process that runs a composed robot's nodes.
CONTAINER_NODE = ("dhc_bringup", "robot_container")


def process_groups(specs, composition=DEFAULT_COMPOSITION):
    """How the nodes of ``specs`` are grouped into processes.

    Parameters
    ----------
    specs : list of NodeSpec
        As returned by :func:`node_specs`.
    composition : str
        ``node``: every node is its own process; ``robot``: the nodes of one robot
        namespace that a container can hold
        (:data:`dhc_bringup.robot_container.COMPONENTS`, under their own names) share one
        process, placed where the robot's first node was; team nodes (namespace ``/``)
        and any other node stay processes of their own.

    Returns
    -------
    list of (NodeSpec, list of NodeSpec)
        ``(process, nodes run in it)``; a container's process spec is
        ``robot_container`` in the robot's namespace, with no parameters of its own.

    Raises
    ------
    TeamFileError
        ``composition`` is not one of :data:`COMPOSITIONS`.
    """
    if composition not in COMPOSITIONS:
        raise TeamFileError("composition", f"must be one of {', '.join(COMPOSITIONS)}, got {composition!r}")
    if composition == "node":
        return [(s, [s]) for s in specs]
    from .robot_container import COMPONENTS
    groups, containers = [], {}
    for s in specs:
        if s.namespace == "/" or s.executable not in COMPONENTS or s.name != s.executable:
            groups.append((s, [s]))
            continue
        if s.namespace not in containers:
            containers[s.namespace] = (NodeSpec(CONTAINER_NODE[0], CONTAINER_NODE[1], CONTAINER_NODE[1],
                                                s.namespace, {}), [])
            groups.append(containers[s.namespace])
        containers[s.namespace][1].append(s)
    return groups
def _check_cmd_vel_types(robot, specs):
    """The navigator and the base driver must agree on ``enable_stamped_cmd_vel`` (Twist or
    TwistStamped on ``cmd_vel``): topics of different types never connect, silently."""
    stamped = {s.executable: bool(s.parameters.get("enable_stamped_cmd_vel", False)) for s in specs
               if s.executable in ("navigator", robot.base_node[1])}
    if len(set(stamped.values())) > 1:
        pairs = " and ".join(f"{k} ({v})" for k, v in sorted(stamped.items()))
        raise TeamFileError(f"robot {robot.name}.parameters",
                            f"enable_stamped_cmd_vel differs between {pairs}: cmd_vel would carry two "
                            "types and the robot would never move")


def _mission_parameters(team, robot, exe, bundle_path, run_dir, names):
    fake = team.use_fake_hardware
    common = {"use_fake_hardware": fake}
    dev = run_dir / "dev"
    if exe == "create_driver":
        p = dict(common)
        if robot.base_given:
            p["model"] = robot.base
        if fake:
            p["port"] = str(dev / f"{robot.name}_create")
        return p
    if exe == "create3_bridge":
        return dict(common)
    if exe == "servo_driver":
        p = dict(common)
        if fake:
            p["port"] = str(dev / f"{robot.name}_servo")
        return p
    if exe == "stereo_driver":
        return dict(common, bundle_path=str(bundle_path)) if fake else dict(common)
    if exe == "triangulation_kf":
        return {"robot_id": robot.name, "bundle_path": str(bundle_path)}
    if exe == "navigator":
        return {"robot_id": robot.name, "bundle_path": str(bundle_path),
                "teammates": [n for n in names if n != robot.name] or [""]}
    if exe == "auction_coordinator":
        p = {"robot_id": robot.name, "bundle_path": str(bundle_path), "team_names": list(names),
             "teammates": [n for n in names if n != robot.name] or [""],
             "start_x": robot.start_pose[0], "start_y": robot.start_pose[1]}
        if team.comm_range_m is not None:
            p["comm_range_m"] = team.comm_range_m
        return p
    return {}


def create3_namespace(team, files, robot):
    """Absolute namespace of a create3 robot's own topics (its create3_bridge's
    ``robot_namespace``, default ``create3``, resolved under ``/<robot>``)."""
    ns = "create3"
    for f in files:
        ns = f.get("create3_bridge", {}).get("robot_namespace", ns)
    ns = str(robot.parameters.get("create3_bridge", {}).get("robot_namespace", ns)).rstrip("/") or "create3"
    return ns if ns.startswith("/") else f"/{robot.name}/{ns}"


def run_relative_parameters(parameters, run_dir):
    """``parameters`` with every absolute path inside ``run_dir`` made relative to it.

    The nodes of a run are started in the run directory (``cwd``), so a relative path
    names the same file for them, and a run directory that is moved or copied (to replay
    it elsewhere) keeps every path it holds valid. Paths outside the run stay absolute.
    """
    root = pathlib.Path(run_dir).resolve()
    out = {}
    for name, value in parameters.items():
        if isinstance(value, str) and value.startswith("/"):
            try:
                rel = pathlib.Path(value).resolve().relative_to(root)
            except ValueError:
                rel = None
            if rel is not None:
                value = str(rel) if str(rel) != "." else "."
        out[name] = value
    return out


def write_params_file(spec, path, run_dir=None):
    """Write one node's parameters as a ROS 2 ``--params-file`` YAML.

    Parameters
    ----------
    spec : NodeSpec
    path : path-like
    run_dir : path-like, optional
        The node runs in this directory: absolute paths inside it are written relative
        to it (:func:`run_relative_parameters`).

    Returns
    -------
    pathlib.Path
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fq = f"{spec.namespace.rstrip('/')}/{spec.name}"
    params = spec.parameters if run_dir is None else run_relative_parameters(spec.parameters, run_dir)
    path.write_text(yaml.safe_dump({fq: {"ros__parameters": params}}, sort_keys=True))
    return path
