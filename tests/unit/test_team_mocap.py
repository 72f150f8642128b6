"""Team file ``mocap_topic``: validation naming the key, and the remapping that every node
of the team gets from both our launcher and the launch files' node specs."""
import os
import stat
import time

import pytest
import yaml

from dhc_bringup import launcher
from dhc_bringup import team as team_mod

BASE = {"name": "t", "scenario": "vii-lab", "use_fake_hardware": True,
        "robots": [{"name": "r1", "start_pose": [0.0, -1.0, 1.57], "mocap_topic": "/vrpn_mocap/tracker_1/pose"},
                   {"name": "r2", "start_pose": [1.0, -1.0, 1.57]}]}
RULE = ("/r1/mocap/pose", "/vrpn_mocap/tracker_1/pose")


def write(tmp_path, doc, name="team.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


def test_every_node_gets_the_mocap_remapping(tmp_path):
    team = team_mod.load_team(write(tmp_path, dict(BASE, record=True, foxglove=True)))
    assert [r.mocap_topic for r in team.robots] == ["/vrpn_mocap/tracker_1/pose", None]
    assert team_mod.mocap_remappings(team) == (RULE,)
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    # the world (publishes /r1/mocap/pose in fake runs), r1's and r2's nodes, recorder, markers, bridge
    assert {s.executable for s in specs} >= {"fake_world", "triangulation_kf", "navigator", "auction_coordinator",
                                             "bag_recorder", "mission_markers", "foxglove_bridge"}
    # the recorder records the graph's real names (the tracker topic), so it is not remapped
    assert all(s.remappings == (() if s.executable == "bag_recorder" else (RULE,)) for s in specs)
    # applying twice adds nothing; a team without the key remaps nothing
    assert team_mod.with_mocap_remappings(team, specs) == specs
    plain = team_mod.load_team(write(tmp_path, dict(BASE, robots=[dict(BASE["robots"][0]) | {"mocap_topic": None},
                                                                  BASE["robots"][1]]), "plain.yaml"))
    assert all(s.remappings == () for s in team_mod.node_specs(plain, tmp_path / "b", tmp_path / "r"))


@pytest.mark.parametrize("value, message", [
    ("vrpn_mocap/r1/pose", "absolute topic name"),          # relative: would resolve under /r1
    ("/vrpn_mocap/r1/pose/", "absolute topic name"),
    ("/vrpn mocap/r1", "absolute topic name"),
    ("/vrpn_mocap//pose", "absolute topic name"),
    ("/vrpn_mocap/1r/pose", "absolute topic name"),         # a token may not start with a digit
    (7, "absolute topic name"),
])
def test_bad_mocap_topic_names_the_key(tmp_path, value, message):
    doc = dict(BASE, robots=[BASE["robots"][1], dict(BASE["robots"][0], mocap_topic=value)])
    with pytest.raises(team_mod.TeamFileError, match=message) as err:
        team_mod.load_team(write(tmp_path, doc))
    assert err.value.field == "robots[1].mocap_topic"


def test_two_robots_on_one_tracker_is_an_error(tmp_path):
    doc = dict(BASE, robots=[BASE["robots"][0], dict(BASE["robots"][1], mocap_topic=BASE["robots"][0]["mocap_topic"])])
    with pytest.raises(team_mod.TeamFileError, match="already robot r1's mocap_topic") as err:
        team_mod.load_team(write(tmp_path, doc))
    assert err.value.field == "robots[1].mocap_topic"


def test_launcher_passes_the_remapping_on_the_command_line(tmp_path, monkeypatch):
    args = tmp_path / "args"
    exe = tmp_path / "node"
    exe.write_text(f"#!/bin/sh\nprintf '%s\\n' \"$@\" > {args}\n")
    exe.chmod(exe.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setattr(launcher, "executable_path", lambda pkg, exe_name: exe)
    spec = team_mod.NodeSpec("dhc_navigation", "navigator", "navigator", "/r1", {"robot_id": "r1"}, (RULE,))
    sup = launcher.Supervisor([spec], tmp_path / "run").start()
    deadline = time.monotonic() + 20
    while sup.alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    sup.stop()
    argv = args.read_text().split("\n")
    assert argv[:5] == ["--ros-args", "-r", "__ns:=/r1", "-r", "__node:=navigator"]
    i = argv.index("-r", 5)
    assert argv[i + 1] == "/r1/mocap/pose:=/vrpn_mocap/tracker_1/pose"
    files = [argv[k + 1] for k, a in enumerate(argv) if a == "--params-file"]
    assert files[0].endswith(os.path.join("config", "navigator.yaml"))           # shipped defaults
    assert files[1].endswith(os.path.join("params", "r1__navigator.yaml"))       # the run's values


def test_rcl_parses_the_rule_and_resolves_the_pose_topic_to_the_tracker(ros_domain):
    """rcl's own argument parser applied to the launcher's rule: r1's relative ``mocap/pose``
    and a root node's ``/r1/mocap/pose`` both resolve to the tracker topic; r2's does not."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, args=["x", "--ros-args", "-r", f"{RULE[0]}:={RULE[1]}"])
    try:
        n1 = rclpy.create_node("navigator", namespace="/r1", context=ctx)
        n0 = rclpy.create_node("markers", namespace="/", context=ctx)
        n2 = rclpy.create_node("navigator", namespace="/r2", context=ctx)
        assert n1.resolve_topic_name("mocap/pose") == RULE[1]
        assert n0.resolve_topic_name("/r1/mocap/pose") == RULE[1]
        assert n2.resolve_topic_name("mocap/pose") == "/r2/mocap/pose"
        for n in (n1, n0, n2):
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
