"""dhc_bringup/launch/{robot,team}.launch.py, without launch/launch_ros (not installable here).

1. Static: every ``launch`` / ``launch_ros`` name they import is part of the Jazzy API,
   the required launch arguments are declared, ``Node`` gets only real keyword arguments.
2. Executed with stand-ins of the launch API: the nodes they would start are exactly
   ``dhc_bringup.team.node_specs`` (package, executable, name, namespace), each with a
   params file at the path and with the content ``dhc_launch`` writes, and every
   executable exists under ``ros2_ws/install/<pkg>/lib/<pkg>/``.
"""
import ast
import importlib.util
import os
import pathlib
import sys
import types

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAUNCH_DIR = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "launch"
INSTALL = ROOT / "ros2_ws" / "install"
FILES = {"robot": LAUNCH_DIR / "robot.launch.py", "team": LAUNCH_DIR / "team.launch.py"}
#: What these files may use of the Jazzy launch / launch_ros API.
JAZZY_API = {("launch", "LaunchDescription"), ("launch.actions", "DeclareLaunchArgument"),
             ("launch.actions", "OpaqueFunction"), ("launch.actions", "LogInfo"),
             ("launch.actions", "IncludeLaunchDescription"), ("launch.actions", "GroupAction"),
             ("launch.substitutions", "LaunchConfiguration"), ("launch.conditions", "IfCondition"),
             ("launch_ros.actions", "Node"), ("launch_ros.actions", "PushRosNamespace")}
#: Keyword arguments of launch_ros.actions.Node (Jazzy) and its ExecuteProcess base.
NODE_KWARGS = {"executable", "package", "name", "namespace", "exec_name", "parameters", "remappings",
               "ros_arguments", "arguments", "output", "emulate_tty", "respawn", "respawn_delay",
               "additional_env", "cwd", "sigterm_timeout", "sigkill_timeout"}
REQUIRED_ARGS = {"robot": {"team_file", "robot", "use_fake_hardware", "run_dir", "bundle"},
                 "team": {"team_file", "use_fake_hardware", "run_dir", "bundle"}}


# ----------------------------------------------------------------------------- static checks
@pytest.mark.parametrize("which", sorted(FILES))
def test_only_jazzy_launch_api_is_used(which):
    tree = ast.parse(FILES[which].read_text())
    used = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("launch", "launch_ros"):
            used |= {(node.module, a.name) for a in node.names}
        if isinstance(node, ast.Import):
            assert not any(a.name.split(".")[0] in ("launch", "launch_ros") for a in node.names)
    assert used and used <= JAZZY_API, used - JAZZY_API
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "Node":
            kws = {k.arg for k in node.keywords}
            assert kws <= NODE_KWARGS and {"package", "executable"} <= kws
            assert not node.args                    # launch_ros Node takes keywords only
    fn = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"]
    assert len(fn) == 1 and not fn[0].args.args


@pytest.mark.parametrize("which", sorted(FILES))
def test_required_arguments_are_declared(which):
    tree = ast.parse(FILES[which].read_text())
    table = next(ast.literal_eval(n.value) for n in tree.body
                 if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", None) == "ARGUMENTS")
    assert REQUIRED_ARGS[which] <= set(table)
    for name, (default, description) in table.items():
        assert default is None or isinstance(default, str), name     # launch argument values are strings
        assert description
    # every LaunchConfiguration("literal") refers to a declared argument
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "LaunchConfiguration" \
                and node.args and isinstance(node.args[0], ast.Constant):
            assert node.args[0].value in table


# ----------------------------------------------------------------------------- executed with stand-ins
class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context.launch_configurations[self.args[0]]


def _fake_launch_modules():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = type("LaunchDescription", (_Recorded,), {})
    actions = types.ModuleType("launch.actions")
    for name in ("DeclareLaunchArgument", "OpaqueFunction", "LogInfo", "IncludeLaunchDescription", "GroupAction"):
        setattr(actions, name, type(name, (_Recorded,), {}))
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = _LaunchConfiguration
    ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = type("Node", (_Recorded,), {})
    return {"launch": launch, "launch.actions": actions, "launch.substitutions": subs,
            "launch_ros": ros, "launch_ros.actions": ros_actions}


def _run(which, monkeypatch, **overrides):
    """Load the launch file with the stand-ins, evaluate it; return (nodes, launch args)."""
    for name, mod in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location(f"dhc_test_{which}_launch", FILES[which])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    (entities,) = ld.args
    config = {}
    for e in entities:
        if type(e).__name__ == "DeclareLaunchArgument":
            config[e.args[0]] = e.kwargs.get("default_value")
    missing = {k for k, v in config.items() if v is None} - set(overrides)
    assert not missing, f"required arguments not given: {missing}"
    config.update({k: str(v) for k, v in overrides.items()})
    context = types.SimpleNamespace(launch_configurations=config)
    nodes = []
    for e in entities:
        if type(e).__name__ == "OpaqueFunction":
            out = e.kwargs["function"](context)
            assert type(out[0]).__name__ == "LogInfo"
            nodes += [n for n in out if type(n).__name__ == "Node"]
    return nodes, config


@pytest.fixture(scope="module")
def team_file(tmp_path_factory):
    """A two-robot fake team with a prebuilt (tiny) bundle."""
    from planner_core.bundle import build_bundle
    base = tmp_path_factory.mktemp("team")
    scenario = {
        "name": "launch", "units": "m",
        "templates": {"ring": {"kind": "polar_grid", "shape": "semicircle", "r_min": 0.3, "r_max": 0.5,
                               "n_radii": 2, "step_deg": 45, "heading": 90, "camera_height": 0.3}},
        "landmarks": [{"id": i, "mean": [x, y, 0.2], "covariance": 0.01} for i, (x, y) in
                      enumerate([(0, 0), (1.5, 0)])],
        "sensor": {"camera": {"width": 54, "height": 43, "focal_px": 52.1, "baseline": 0.12}, "pixel_cov": "P_r2"},
        "covariance": {"n_l": 4, "n_a": 2, "n_t": 8, "kappa_l": 6, "kappa_a": 4, "lambda_max": "auto"},
        "dp": {"rho": 0.01, "gamma": 0.9}, "clustering": {"max_size": 3},
        "team": {"comm_range": 5.0, "step_length": 0.05, "robots": [{"id": "r1", "start": [0.7, 1.5]}]},
    }
    build_bundle(scenario, base / "bundle", workers=1, progress=False)
    path = base / "team.yaml"
    path.write_text(yaml.safe_dump({
        "name": "launch-test", "bundle": "bundle", "use_fake_hardware": True, "parameters": ["robot.yaml"],
        "robots": [{"name": "r1", "start_pose": [0.0, -1.0, 1.57]},
                   {"name": "r2", "start_pose": [1.0, -1.0, 1.57],
                    "parameters": {"triangulation_kf": {"pixel_covariance": "P_r2"}}}]}))
    return path


def _expected(team_path, run_dir, fake=True, extra=None):
    import dataclasses

    from dhc_bringup import team as team_mod
    team = team_mod.load_team(team_path)
    team = dataclasses.replace(team, use_fake_hardware=fake)
    return team_mod.node_specs(team, team.bundle, run_dir, extra=extra)


def _check_node(node, spec, run_dir):
    kw = node.kwargs
    assert (kw["package"], kw["executable"], kw["name"], kw["namespace"]) == \
        (spec.package, spec.executable, spec.name, spec.namespace)
    exe = INSTALL / spec.package / "lib" / spec.package / spec.executable
    assert exe.is_file() and os.access(exe, os.X_OK), exe
    config, pfile = (pathlib.Path(f) for f in kw["parameters"])
    # first the package's shipped defaults (a params file rcl accepts), then the run's values
    assert config == INSTALL / spec.package / "share" / spec.package / "config" / f"{spec.executable}.yaml"
    assert list(yaml.safe_load(config.read_text())) == [f"/**/{spec.executable}"]
    stem = f"{spec.namespace.strip('/') or 'world'}__{spec.name}"
    assert pfile == pathlib.Path(run_dir).resolve() / "params" / f"{stem}.yaml"
    doc = yaml.safe_load(pfile.read_text())
    fq = f"{spec.namespace.rstrip('/')}/{spec.name}"
    # paths inside the run are written relative to it, and the node runs in the run directory
    from dhc_bringup.team import run_relative_parameters
    want = run_relative_parameters(spec.parameters, run_dir)
    assert doc == {fq: {"ros__parameters": yaml.safe_load(yaml.safe_dump(want))}}
    assert kw["cwd"] == str(pathlib.Path(run_dir).resolve())
    assert kw["remappings"] == [tuple(r) for r in spec.remappings]


def test_team_launch_starts_what_the_launcher_starts(team_file, tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    nodes, _ = _run("team", monkeypatch, team_file=team_file, run_dir=run_dir, visualize="false")
    want = _expected(team_file, run_dir.resolve())
    assert len(nodes) == len(want) == 1 + 2 * 6
    for node, spec in zip(nodes, want):
        _check_node(node, spec, run_dir)
    assert nodes[0].kwargs["executable"] == "fake_world"


def test_team_launch_options(team_file, tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    nodes, _ = _run("team", monkeypatch, team_file=team_file, run_dir=run_dir, use_fake_hardware="false",
                    record="true", foxglove="true", foxglove_port="9001")
    by_exe = {n.kwargs["executable"]: n for n in nodes}
    assert "fake_world" not in by_exe                  # real hardware: no fake world
    for exe in ("bag_recorder", "mission_markers", "foxglove_bridge"):
        pkg = by_exe[exe].kwargs["package"]
        assert (INSTALL / pkg / "lib" / pkg / exe).is_file()
    rec = yaml.safe_load(pathlib.Path(by_exe["bag_recorder"].kwargs["parameters"][-1]).read_text())
    out = pathlib.Path(rec["/bag_recorder"]["ros__parameters"]["output_dir"])
    assert out.parent == pathlib.Path(".") and out.name.startswith("bag_")     # relative to the run
    assert by_exe["bag_recorder"].kwargs["cwd"] == str(run_dir.resolve())
    mk = yaml.safe_load(pathlib.Path(by_exe["mission_markers"].kwargs["parameters"][-1]).read_text())
    assert mk["/mission_markers"]["ros__parameters"]["robot_names"] == ["r1", "r2"]
    fox = yaml.safe_load(pathlib.Path(by_exe["foxglove_bridge"].kwargs["parameters"][-1]).read_text())
    assert fox["/foxglove_bridge"]["ros__parameters"]["port"] == 9001
    expected = fox["/foxglove_bridge"]["ros__parameters"]["expected_topics"]
    assert "/mission/markers visualization_msgs/msg/MarkerArray latched" in expected
    assert "/r2/odom nav_msgs/msg/Odometry" in expected and not any("fake_world" in e for e in expected)


def test_team_launch_robot_subset(team_file, tmp_path, monkeypatch):
    nodes, _ = _run("team", monkeypatch, team_file=team_file, run_dir=tmp_path / "w", robots="none")
    assert [n.kwargs["executable"] for n in nodes] == ["fake_world", "mission_markers"]
    nodes, _ = _run("team", monkeypatch, team_file=team_file, run_dir=tmp_path / "w", robots="r2",
                    visualize="false")
    assert {n.kwargs["namespace"] for n in nodes} == {"/", "/r2"} and len(nodes) == 7
    with pytest.raises(ValueError, match="r5"):
        _run("team", monkeypatch, team_file=team_file, run_dir=tmp_path / "w", robots="r1,r5")


def test_robot_launch_starts_one_robot(team_file, tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    nodes, _ = _run("robot", monkeypatch, team_file=team_file, robot="r2", run_dir=run_dir)
    want = [s for s in _expected(team_file, run_dir.resolve()) if s.namespace == "/r2"]
    assert len(nodes) == len(want) == 6
    for node, spec in zip(nodes, want):
        _check_node(node, spec, run_dir)
    tri = yaml.safe_load((run_dir / "params" / "r2__triangulation_kf.yaml").read_text())
    assert tri["/r2/triangulation_kf"]["ros__parameters"]["pixel_covariance"] == "P_r2"   # team override
    # the replay finds this robot's estimator parameters next to a bag in the run directory
    from dhc_replay.estimator_setup import run_params_file
    assert run_params_file(run_dir / "bag_r2_x", "r2") == run_dir.resolve() / "params" / "r2__triangulation_kf.yaml"
    nodes, _ = _run("robot", monkeypatch, team_file=team_file, robot="r1", run_dir=run_dir, with_world="true",
                    record="true")
    assert [n.kwargs["executable"] for n in nodes][0] == "fake_world"
    assert nodes[-1].kwargs["executable"] == "bag_recorder" and nodes[-1].kwargs["namespace"] == "/r1"


def test_robot_launch_hardware_arguments(team_file, tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    hw = {"create_port": "/dev/serial/by-id/usb-FTDI_create", "servo_port": "/dev/ttyUSB1", "servo_id": "3",
          "servo_baud": "1000000", "cti_path": "/opt/spinnaker/Spinnaker_GenTL.cti", "left_serial": "1111",
          "right_serial": "2222", "calibration_dir": "/etc/dhc/calib", "bias_file": "/etc/dhc/bias.json"}
    nodes, _ = _run("robot", monkeypatch, team_file=team_file, robot="r1", run_dir=run_dir,
                    use_fake_hardware="false", **hw)
    extra = {"create_driver": {"port": hw["create_port"]},
             "servo_driver": {"port": hw["servo_port"], "servo_id": 3, "baud": 1000000},
             "stereo_driver": {"cti_path": hw["cti_path"], "left_serial": "1111", "right_serial": "2222",
                               "calibration_dir": "/etc/dhc/calib"},
             "triangulation_kf": {"calibration_dir": "/etc/dhc/calib", "bias_file": "/etc/dhc/bias.json"}}
    want = [s for s in _expected(team_file, run_dir.resolve(), fake=False, extra=extra) if s.namespace == "/r1"]
    for node, spec in zip(nodes, want):
        _check_node(node, spec, run_dir)
    servo = yaml.safe_load((run_dir / "params" / "r1__servo_driver.yaml").read_text())
    p = servo["/r1/servo_driver"]["ros__parameters"]
    assert (p["port"], p["servo_id"], p["baud"], p["use_fake_hardware"]) == ("/dev/ttyUSB1", 3, 1000000, False)
    # in fake mode the hardware arguments are ignored: ports are the fake world's pty links
    nodes, _ = _run("robot", monkeypatch, team_file=team_file, robot="r1", run_dir=tmp_path / "fake", **hw)
    create = yaml.safe_load((tmp_path / "fake" / "params" / "r1__create_driver.yaml").read_text())
    assert create["/r1/create_driver"]["ros__parameters"]["port"].endswith("dev/r1_create")


def test_bad_arguments_are_rejected(team_file, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="robot: 'r9'"):
        _run("robot", monkeypatch, team_file=team_file, robot="r9", run_dir=tmp_path)
    with pytest.raises(ValueError, match="use_fake_hardware"):
        _run("team", monkeypatch, team_file=team_file, run_dir=tmp_path, use_fake_hardware="maybe")
    from dhc_bringup.team import TeamFileError
    with pytest.raises(TeamFileError):
        _run("team", monkeypatch, team_file=tmp_path / "missing.yaml", run_dir=tmp_path)
    with pytest.raises(AssertionError, match="required"):
        _run("robot", monkeypatch, team_file=team_file, run_dir=tmp_path)        # no robot given


def test_launch_params_files_are_named_like_the_launchers(team_file, tmp_path, monkeypatch):
    """Supervisor._spawn and the launch files write the same params file for a spec."""
    from dhc_bringup import launcher
    from dhc_bringup.team import NodeSpec
    spec = NodeSpec("dhc_triangulation", "triangulation_kf", "triangulation_kf", "/r1", {"max_range_m": 0.8})
    started = []
    monkeypatch.setattr(launcher.subprocess, "Popen",
                        lambda cmd, **k: started.append(cmd) or types.SimpleNamespace(pid=1, poll=lambda: None))
    (tmp_path / "a" / "logs").mkdir(parents=True)
    launcher.Supervisor([spec], tmp_path / "a")._spawn(spec, "/bin/true")
    config = INSTALL / "dhc_triangulation" / "share" / "dhc_triangulation" / "config" / "triangulation_kf.yaml"
    run_file = (tmp_path / "a" / "params" / "r1__triangulation_kf.yaml").resolve()
    # the shipped defaults first, then the run's values (later --params-file wins)
    assert started[0][-4:] == ["--params-file", str(config), "--params-file", str(run_file)]
    for name, mod in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec_mod = importlib.util.spec_from_file_location("dhc_test_robot_launch2", FILES["robot"])
    module = importlib.util.module_from_spec(spec_mod)
    spec_mod.loader.exec_module(module)
    (node,) = module.launch_nodes([spec], tmp_path / "b")
    assert node.kwargs["parameters"][0] == str(config)
    written = pathlib.Path(node.kwargs["parameters"][-1])
    assert written.relative_to(tmp_path / "b") == pathlib.Path("params/r1__triangulation_kf.yaml")
    assert written.read_text() == (tmp_path / "a" / "params" / "r1__triangulation_kf.yaml").read_text()


def test_launch_files_remap_the_robots_mocap_topic(team_file, tmp_path, monkeypatch):
    """A robot's team-file ``mocap_topic`` reaches every launch_ros Node as a remapping,
    including the tools the launch files add themselves (recorder, markers)."""
    doc = yaml.safe_load(team_file.read_text())
    doc["bundle"] = str(team_file.parent / "bundle")
    doc["parameters"] = []
    doc["robots"][1]["mocap_topic"] = "/vrpn_mocap/tracker_2/pose"
    path = tmp_path / "mocap.yaml"
    path.write_text(yaml.safe_dump(doc))
    rule = ("/r2/mocap/pose", "/vrpn_mocap/tracker_2/pose")
    nodes, _ = _run("team", monkeypatch, team_file=path, run_dir=tmp_path / "team", record="true")
    assert {n.kwargs["executable"] for n in nodes} >= {"fake_world", "navigator", "bag_recorder", "mission_markers"}
    assert all(n.kwargs["remappings"] == ([] if n.kwargs["executable"] == "bag_recorder" else [rule]) for n in nodes)
    nodes, _ = _run("robot", monkeypatch, team_file=path, robot="r2", run_dir=tmp_path / "robot", record="true")
    assert len(nodes) == 7
    assert all(n.kwargs["remappings"] == ([] if n.kwargs["executable"] == "bag_recorder" else [rule]) for n in nodes)
