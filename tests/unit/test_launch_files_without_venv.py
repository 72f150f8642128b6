"""The launch files run under an interpreter that cannot see the project's venv.

``ros2 launch`` on a full install (and in docker/robot.Dockerfile) runs launch files with
the system Python: it sees the ROS packages, PyYAML and the sourced workspace, not the
venv that holds planner_core, dhc_hardware, numpy 2 and the rest. Each launch file is
therefore run here by the base interpreter with ``-I -S`` (no site-packages, no venv, no
PYTHON* variables) and a ``sys.path`` of only

* stand-ins of ``launch`` / ``launch_ros`` (written below; they record the actions),
* PyYAML and ament_index_python (python3-yaml and the ROS package of a full install),
* the installed workspace packages (ros2_ws/install/*/lib/python3.*/site-packages),

and must produce the node descriptions ``dhc_bringup.team.node_specs`` gives, loading
neither numpy nor planner_core, dhc_hardware nor rclpy. The bundle is checked (or built)
by the venv's ``dhc-plan`` (``DHC_PLAN``), as in the Docker image.
"""
import json
import os
import pathlib
import subprocess
import sys
import textwrap

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAUNCH_DIR = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "launch"
INSTALL = ROOT / "ros2_ws" / "install"
DHC_PLAN = pathlib.Path(sys.prefix) / "bin" / "dhc-plan"
#: Modules the launch path must not need (the venv's, or rclpy: nodes only).
FORBIDDEN = ("numpy", "scipy", "planner_core", "dhc_hardware", "rclpy", "cv2", "rosbags", "mcap")

STANDINS = {
    "launch/__init__.py": """
        class LaunchDescription:
            def __init__(self, entities=()):
                self.entities = list(entities)
    """,
    "launch/actions.py": """
        class _Action:
            def __init__(self, *args, **kwargs):
                self.args, self.kwargs = args, kwargs

        class DeclareLaunchArgument(_Action):
            pass

        class OpaqueFunction(_Action):
            pass

        class LogInfo(_Action):
            pass

        def __getattr__(name):
            return type(name, (_Action,), {})
    """,
    "launch/substitutions.py": """
        class LaunchConfiguration:
            def __init__(self, name, default=None):
                self.name = name

            def perform(self, context):
                return context.launch_configurations[self.name]
    """,
    "launch_ros/__init__.py": "",
    "launch_ros/actions.py": """
        class Node:
            def __init__(self, **kwargs):
                self.kwargs = kwargs
    """,
}

CHILD = """
import importlib.util, json, sys, types
sys.path[:0] = json.loads(sys.argv[3])
assert sys.prefix == sys.base_prefix and not any(".venv" in p for p in sys.path), sys.path
spec = importlib.util.spec_from_file_location("launch_file_under_test", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
entities = module.generate_launch_description().entities
config = {e.args[0]: e.kwargs.get("default_value") for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
config.update(json.loads(sys.argv[2]))
missing = sorted(k for k, v in config.items() if v is None)
assert not missing, missing
context = types.SimpleNamespace(launch_configurations=config)
nodes = []
for e in entities:
    if type(e).__name__ == "OpaqueFunction":
        nodes += [a.kwargs for a in e.kwargs["function"](context) if type(a).__name__ == "Node"]
print(json.dumps({"nodes": nodes, "modules": sorted(sys.modules)}))
"""


def _base_python():
    return getattr(sys, "_base_executable", None) or sys.executable


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    """sys.path of a 'system Python of a full install' (see the module docstring)."""
    base = tmp_path_factory.mktemp("sysroot")
    for rel, text in STANDINS.items():
        (base / "standins" / rel).parent.mkdir(parents=True, exist_ok=True)
        (base / "standins" / rel).write_text(textwrap.dedent(text))
    import ament_index_python
    import yaml as yaml_mod
    sysdir = base / "system"
    sysdir.mkdir()
    for mod, names in ((yaml_mod, ("yaml", "_yaml")), (ament_index_python, ("ament_index_python",))):
        site = pathlib.Path(mod.__file__).resolve().parents[1]
        for entry in site.iterdir():
            if entry.name in names or any(entry.name.startswith(n + ".") for n in names):
                (sysdir / entry.name).symlink_to(entry)
    workspace = sorted(str(p) for p in INSTALL.glob("*/lib/python3.*/site-packages"))
    assert workspace
    return [str(base / "standins"), str(sysdir)] + workspace


def _run_launch(paths, which, args, env=None):
    environment = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp"),
                   "DHC_PLAN": str(DHC_PLAN), "AMENT_PREFIX_PATH": os.environ["AMENT_PREFIX_PATH"]}
    environment.update(env or {})
    return subprocess.run([_base_python(), "-I", "-S", "-c", CHILD, str(LAUNCH_DIR / which),
                           json.dumps({k: str(v) for k, v in args.items()}), json.dumps(paths)],
                          capture_output=True, text=True, timeout=300, env=environment)


SCENARIO = {
    "name": "launch-novenv", "units": "m",
    "templates": {"ring": {"kind": "polar_grid", "shape": "semicircle", "r_min": 0.3, "r_max": 0.5,
                           "n_radii": 2, "step_deg": 45, "heading": 90, "camera_height": 0.3}},
    "landmarks": [{"id": i, "mean": [x, y, 0.2], "covariance": 0.01} for i, (x, y) in enumerate([(0, 0), (1.5, 0)])],
    "sensor": {"camera": {"width": 54, "height": 43, "focal_px": 52.1, "baseline": 0.12}, "pixel_cov": "P_r2"},
    "covariance": {"n_l": 4, "n_a": 2, "n_t": 8, "kappa_l": 6, "kappa_a": 4, "lambda_max": "auto"},
    "dp": {"rho": 0.01, "gamma": 0.9}, "clustering": {"max_size": 3},
    "team": {"comm_range": 5.0, "step_length": 0.05, "robots": [{"id": "r1", "start": [0.7, 1.5]}]},
}
ROBOTS = [{"name": "r1", "start_pose": [0.0, -1.0, 1.57]}, {"name": "r2", "start_pose": [1.0, -1.0, 1.57]}]


@pytest.fixture(scope="module")
def team_files(tmp_path_factory):
    """Two fake teams: one with a prebuilt bundle, one with only a scenario file."""
    from planner_core.bundle import build_bundle
    base = tmp_path_factory.mktemp("teams")
    build_bundle(SCENARIO, base / "bundle", workers=1, progress=False)
    (base / "scenario.yaml").write_text(yaml.safe_dump(SCENARIO))
    common = {"use_fake_hardware": True, "parameters": ["robot.yaml"], "robots": ROBOTS}
    (base / "bundled.yaml").write_text(yaml.safe_dump({"name": "bundled", "bundle": "bundle", **common}))
    (base / "scenario_team.yaml").write_text(yaml.safe_dump({"name": "scen", "scenario": "scenario.yaml", **common}))
    return base


def _expected(team_path, run_dir, bundle):
    from dhc_bringup import team as team_mod
    return team_mod.node_specs(team_mod.load_team(team_path), bundle, run_dir)


def _check(out, want, run_dir):
    got = [(n["package"], n["executable"], n["name"], n["namespace"]) for n in out["nodes"]]
    assert got == [(s.package, s.executable, s.name, s.namespace) for s in want]
    for n in out["nodes"]:
        defaults, pfile = n["parameters"]           # the package's shipped defaults, then the run's file
        assert pathlib.Path(defaults) == INSTALL / n["package"] / "share" / n["package"] / "config" / \
            f"{n['executable']}.yaml"
        assert pathlib.Path(pfile).is_file() and pathlib.Path(pfile).parent == run_dir.resolve() / "params"
        assert (INSTALL / n["package"] / "lib" / n["package"] / n["executable"]).is_file()
    loaded = {m.split(".")[0] for m in out["modules"]}
    assert not loaded & set(FORBIDDEN), loaded & set(FORBIDDEN)
    assert {"dhc_bringup", "launch", "launch_ros", "yaml"} <= loaded


def test_team_launch_runs_without_the_venv(paths, team_files, tmp_path):
    run_dir = tmp_path / "run"
    proc = _run_launch(paths, "team.launch.py", {"team_file": team_files / "bundled.yaml", "run_dir": run_dir,
                                                 "visualize": "true", "record": "true"})
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    want = _expected(team_files / "bundled.yaml", run_dir.resolve(), team_files / "bundle")
    execs = [n["executable"] for n in out["nodes"]]
    assert execs[:len(want)] == [s.executable for s in want]
    assert execs[len(want):] == ["bag_recorder", "mission_markers"]
    _check({**out, "nodes": out["nodes"][:len(want)]}, want, run_dir)


def test_robot_launch_runs_without_the_venv(paths, team_files, tmp_path):
    run_dir = tmp_path / "run"
    proc = _run_launch(paths, "robot.launch.py", {"team_file": team_files / "bundled.yaml", "robot": "r2",
                                                  "run_dir": run_dir})
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    want = [s for s in _expected(team_files / "bundled.yaml", run_dir.resolve(), team_files / "bundle")
            if s.namespace == "/r2"]
    assert len(want) == 6
    _check(out, want, run_dir)


def test_the_bundle_is_built_with_dhc_plan(paths, team_files, tmp_path):
    run_dir = tmp_path / "run"
    proc = _run_launch(paths, "robot.launch.py", {"team_file": team_files / "scenario_team.yaml", "robot": "r1",
                                                  "run_dir": run_dir})
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    from planner_core.bundle import load_bundle
    bundle = load_bundle(run_dir / "bundle")                       # built by dhc-plan, valid
    assert len(bundle.landmarks) == 2
    want = [s for s in _expected(team_files / "scenario_team.yaml", run_dir.resolve(), run_dir.resolve() / "bundle")
            if s.namespace == "/r1"]
    _check(out, want, run_dir)
    tri = yaml.safe_load((run_dir / "params" / "r1__triangulation_kf.yaml").read_text())
    assert "bundle" in json.dumps(tri)


def test_missing_dhc_plan_and_bad_bundles_are_clear_errors(paths, team_files, tmp_path):
    args = {"team_file": team_files / "bundled.yaml", "robot": "r1", "run_dir": tmp_path / "run"}
    proc = _run_launch(paths, "robot.launch.py", args, env={"DHC_PLAN": ""})
    assert proc.returncode != 0
    assert "BundleToolError" in proc.stderr and "DHC_PLAN" in proc.stderr
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "manifest.json").write_text("{not json")
    proc = _run_launch(paths, "robot.launch.py", {**args, "bundle": broken})
    assert proc.returncode != 0 and "dhc-plan check" in proc.stderr and str(broken) in proc.stderr
