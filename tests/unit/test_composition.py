"""Team file ``composition`` (issue 14): validation, process grouping, the container's
command line (launcher and launch files) and its argument parsing."""
import stat
import sys
import types

import pytest
import yaml

from dhc_bringup import launcher
from dhc_bringup import team as team_mod
from dhc_bringup.robot_container import COMPONENTS, ContainerError, component_class, parse_args

BASE = {"name": "t", "scenario": "vii-lab", "use_fake_hardware": True, "record": True,
        "lifecycle_manager": True,
        "robots": [{"name": "r1", "start_pose": [0.0, -1.0, 1.57]},
                   {"name": "r2", "start_pose": [1.0, -1.0, 1.57]}]}


def write(tmp_path, doc, name="team.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


def test_composition_key_defaults_to_a_process_per_node(tmp_path):
    assert team_mod.load_team(write(tmp_path, BASE)).composition == "node"
    assert team_mod.load_team(write(tmp_path, dict(BASE, composition="robot"), "c.yaml")).composition == "robot"
    assert team_mod.load_team(write(tmp_path, dict(BASE, composition="node"), "n.yaml")).composition == "node"


@pytest.mark.parametrize("value", ["team", "Robot", 1, True, None, ["robot"]])
def test_bad_composition_names_the_field(tmp_path, value):
    with pytest.raises(team_mod.TeamFileError) as err:
        team_mod.load_team(write(tmp_path, dict(BASE, composition=value)))
    assert err.value.field == "composition" and "node, robot" in str(err.value)


def test_robot_composition_groups_each_robots_nodes(tmp_path):
    team = team_mod.load_team(write(tmp_path, dict(BASE, composition="robot")))
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    assert team_mod.process_groups(specs, "node") == [(s, [s]) for s in specs]
    groups = team_mod.process_groups(specs, team.composition)
    procs = [(p.namespace, p.executable) for p, _ in groups]
    assert procs == [("/", "bag_recorder"), ("/", "fake_world"),
                     ("/r1", "robot_container"), ("/r2", "robot_container")]
    want = ["create_driver", "servo_driver", "stereo_driver", "triangulation_kf", "navigator",
            "auction_coordinator", "lifecycle_manager"]
    for proc, members in groups[2:]:
        assert proc.package == "dhc_bringup" and proc.parameters == {}
        assert [m.executable for m in members] == want            # start order kept
        assert {m.namespace for m in members} == {proc.namespace}
        assert all(m in specs for m in members)                    # the same specs, parameters included
    with pytest.raises(team_mod.TeamFileError):
        team_mod.process_groups(specs, "team")


def test_a_renamed_or_unknown_node_keeps_its_own_process():
    specs = [team_mod.NodeSpec("dhc_navigation", "navigator", "navigator", "/r1", {}),
             team_mod.NodeSpec("dhc_navigation", "navigator", "nav2", "/r1", {}),
             team_mod.NodeSpec("dhc_recorder", "bag_recorder", "bag_recorder", "/r1", {})]
    groups = team_mod.process_groups(specs, "robot")
    assert [(p.executable, [m.name for m in ms]) for p, ms in groups] == [
        ("robot_container", ["navigator"]), ("navigator", ["nav2"]), ("bag_recorder", ["bag_recorder"])]


def test_supervisor_starts_one_container_per_robot(tmp_path, monkeypatch):
    calls = []

    def popen(cmd, **kw):
        calls.append((cmd, kw))
        return types.SimpleNamespace(pid=10 + len(calls), poll=lambda: None)

    monkeypatch.setattr(launcher.subprocess, "Popen", popen)
    monkeypatch.setattr(launcher, "executable_path", lambda pkg, exe: f"/x/{pkg}/{exe}")
    team = team_mod.load_team(write(tmp_path, dict(BASE, composition="robot", record=False)))
    run = tmp_path / "run"
    specs = team_mod.node_specs(team, tmp_path / "bundle", run)
    sup = launcher.Supervisor(specs, run, composition=team.composition).start()
    assert [n.label for n in sup.nodes] == ["/fake_world", "/r1/robot_container", "/r2/robot_container"]
    cmd, kw = calls[1]
    nodes = [cmd[i + 1] for i, a in enumerate(cmd) if a == "--node"]
    assert cmd[0] == "/x/dhc_bringup/robot_container" and nodes[0] == "create_driver" and len(nodes) == 7
    ros = cmd[cmd.index("--ros-args"):]
    assert ros[:3] == ["--ros-args", "-r", "__ns:=/r1"] and not any(a.startswith("__node:=") for a in ros)
    files = [ros[i + 1] for i, a in enumerate(ros) if a == "--params-file"]
    # each node's shipped defaults, then its run file (launch_support.params_files)
    assert [f.rsplit("/", 1)[1] for f in files] == [x for n in nodes for x in (f"{n}.yaml", f"r1__{n}.yaml")]
    nav = yaml.safe_load(open(files[2 * nodes.index("navigator") + 1]))
    assert nav["/r1/navigator"]["ros__parameters"]["teammates"] == ["r2"]
    assert kw["cwd"] == str(run) and (run / "logs" / "r1__robot_container.log").exists()
    assert [m.executable for m in sup.nodes[1].members] == nodes


def test_dead_container_is_reported_as_the_robot(tmp_path, monkeypatch):
    """The supervisor reports a crashed container by its robot, like a dead node."""
    crash = tmp_path / "crash"
    crash.write_text("#!/bin/sh\necho \"[ERROR] [r1.navigator]: boom $*\"\nexit 1\n")
    crash.chmod(crash.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setattr(launcher, "executable_path", lambda pkg, exe: crash)
    specs = [team_mod.NodeSpec("dhc_navigation", "navigator", "navigator", "/r1", {}),
             team_mod.NodeSpec("dhc_auction", "auction_coordinator", "auction_coordinator", "/r1", {})]
    sup = launcher.Supervisor(specs, tmp_path / "run", composition="robot").start()
    import time
    deadline = time.monotonic() + 10
    while not sup.deaths and time.monotonic() < deadline:
        sup.poll()
        time.sleep(0.05)
    assert sup.deaths == [("/r1/robot_container", 1)]
    assert sup.alive("/r1") == []
    log = (tmp_path / "run" / "logs" / "r1__robot_container.log").read_text()
    assert "[r1.navigator]: boom --node navigator --node auction_coordinator --ros-args" in log
    sup.stop()


def test_container_arguments(tmp_path):
    pfile = tmp_path / "a.yaml"
    pfile.write_text("/r1/navigator:\n  ros__parameters:\n    max_speed_mps: 0.2\n")
    opts = parse_args(["--node", "navigator", "--node", "servo_driver", "--ros-args", "-r", "__ns:=/r1",
                       "--params-file", str(pfile)])
    assert opts.nodes == ["navigator", "servo_driver"] and opts.executor == "events"
    assert parse_args(["--node", "navigator", "--executor", "single"]).executor == "single"
    with pytest.raises(SystemExit):
        parse_args(["--node", "navigator", "--executor", "tokio"])
    assert parse_args(["--node", "navigator", "--threads", "2"]).threads == 2
    with pytest.raises(SystemExit):
        parse_args(["--node", "navigator", "--threads", "0"])
    with pytest.raises(SystemExit):
        parse_args(["--ros-args", "-r", "__ns:=/r1"])              # no node


def test_every_component_names_its_node_class():
    assert set(COMPONENTS) >= {exe for _, exe in team_mod.ROBOT_NODES} | {"lifecycle_manager", "create3_bridge"}
    from rclpy.node import Node
    for exe, target in COMPONENTS.items():
        cls = component_class(exe)
        assert issubclass(cls, Node), target
        # the class is what the node's own executable runs
        src = sys.modules[cls.__module__].__loader__.get_source(cls.__module__)
        assert f"run_node({cls.__name__}" in src, target
    with pytest.raises(ContainerError, match="bag_recorder"):
        component_class("bag_recorder")


def test_launch_support_builds_a_container_action(tmp_path, monkeypatch):
    from dhc_bringup import launch_support
    team = team_mod.load_team(write(tmp_path, dict(BASE, record=False)))
    specs = [s for s in team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run") if s.namespace == "/r2"]
    made = []
    node_class = lambda **kw: made.append(kw) or kw       # noqa: E731  stand-in of launch_ros Node
    launch_support.launch_nodes(specs, tmp_path / "run", node_class, "robot")
    (kw,) = made
    assert kw["executable"] == "robot_container" and kw["namespace"] == "/r2" and "name" not in kw
    assert kw["arguments"][::2] == ["--node"] * len(specs)
    assert [p.rsplit("/", 1)[1] for p in kw["parameters"]] == [x for s in specs
                                                               for x in (f"{s.name}.yaml", f"r2__{s.name}.yaml")]
    made.clear()
    launch_support.launch_nodes(specs, tmp_path / "run", node_class)
    assert [k["name"] for k in made] == [s.name for s in specs]
    assert launch_support.composition({"composition": "", "team_file": str(tmp_path / "team.yaml")}) == "node"
    assert launch_support.composition({"composition": "robot"}) == "robot"
    with pytest.raises(ValueError, match="composition"):
        launch_support.composition({"composition": "proc"})
