"""dhc_bringup.team: the per-robot ``base`` key (create2 | create1 | create3)."""
import pytest
import yaml

from dhc_bringup import team as team_mod


def write(tmp_path, doc, name="team.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


def team_doc(*robots, **top):
    doc = {"name": "t", "scenario": "vii-lab", "use_fake_hardware": True,
           "robots": [dict({"name": f"r{i + 1}", "start_pose": [float(i), -1.0, 1.57]}, **r)
                      for i, r in enumerate(robots)]}
    doc.update(top)
    return doc


def specs_of(tmp_path, doc):
    team = team_mod.load_team(write(tmp_path, doc))
    return team, team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")


def test_default_base_is_create2_and_unchanged_teams_get_the_same_nodes(tmp_path):
    team, specs = specs_of(tmp_path, team_doc({}, {}))
    assert [r.base for r in team.robots] == ["create2", "create2"]
    assert [s.executable for s in specs if s.namespace == "/r1"] == [exe for _, exe in team_mod.ROBOT_NODES]
    world = specs[0].parameters
    assert "create3_namespaces" not in world and "robot_models" not in world   # as before this key existed
    create = [s for s in specs if s.executable == "create_driver"][0]
    assert "model" not in create.parameters


def test_mixed_team_runs_the_bridge_for_the_create3(tmp_path):
    team, specs = specs_of(tmp_path, team_doc({"base": "create2"}, {"base": "create3"}, {"base": "create1"},
                                              lifecycle_manager=True))
    by_ns = {}
    for s in specs:
        by_ns.setdefault(s.namespace, []).append(s)
    r1, r2, r3 = ([s.executable for s in by_ns[f"/r{i}"]] for i in (1, 2, 3))
    assert r1[0] == "create_driver" and r3[0] == "create_driver"
    assert r2[0] == "create3_bridge" and "create_driver" not in r2
    bridge = by_ns["/r2"][0]
    assert bridge.package == "dhc_create3_bridge" and bridge.parameters["use_fake_hardware"] is True
    assert bridge.parameters["autostart"] is False
    manager = [s for s in by_ns["/r2"] if s.executable == "lifecycle_manager"][0]
    assert manager.parameters["node_names"] == ["create3_bridge", "servo_driver"]
    assert [s for s in by_ns["/r1"] if s.executable == "lifecycle_manager"][0].parameters["node_names"] == \
        ["create_driver", "servo_driver"]
    assert by_ns["/r1"][0].parameters["model"] == "create2" and by_ns["/r3"][0].parameters["model"] == "create1"
    assert "port" in by_ns["/r1"][0].parameters and "port" not in bridge.parameters
    world = specs[0].parameters
    assert world["create3_namespaces"] == ["", "/r2/create3", ""]
    assert world["robot_models"] == ["create2", "", "create1"]


def test_create3_namespace_follows_the_bridge_parameter(tmp_path):
    params = tmp_path / "robot.yaml"
    params.write_text(yaml.safe_dump({"create3_bridge": {"robot_namespace": "base"}}))
    doc = team_doc({"base": "create3"},
                   {"base": "create3", "parameters": {"create3_bridge": {"robot_namespace": "/robot2"}}},
                   parameters=["robot.yaml"])
    _, specs = specs_of(tmp_path, doc)
    assert specs[0].parameters["create3_namespaces"] == ["/r1/base", "/robot2"]


@pytest.mark.parametrize("robot,field,message", [
    ({"base": "create4"}, "robots[0].base", "one of create2, create1, create3"),
    ({"base": "create3", "parameters": {"create_driver": {"port": "/dev/x"}}},
     "robots[0].parameters.create_driver", "runs create3_bridge"),
    ({"parameters": {"create3_bridge": {"max_speed_mps": 0.2}}},
     "robots[0].parameters.create3_bridge", "runs create_driver"),
    ({"parameters": {"create_driver": {"model": "create3"}}},
     "robots[0].parameters.create_driver.model", "base: create3"),
    ({"base": "create1", "parameters": {"create_driver": {"model": "create2"}}},
     "robots[0].base", "conflicts"),
])
def test_invalid_bases_name_the_field(tmp_path, robot, field, message):
    with pytest.raises(team_mod.TeamFileError, match=message) as err:
        team_mod.load_team(write(tmp_path, team_doc(robot)))
    assert err.value.field == field


def test_model_in_a_parameter_file_still_names_the_base(tmp_path):
    params = tmp_path / "robot.yaml"
    params.write_text(yaml.safe_dump({"create_driver": {"model": "create1"}}))
    team = team_mod.load_team(write(tmp_path, team_doc({}, parameters=["robot.yaml"])))
    assert team.robots[0].base == "create1"
    team = team_mod.load_team(write(tmp_path, team_doc({"base": "create2"}, parameters=["robot.yaml"])))
    specs = team_mod.node_specs(team, tmp_path / "b", tmp_path / "r")
    assert [s for s in specs if s.executable == "create_driver"][0].parameters["model"] == "create2"  # base wins
    params.write_text(yaml.safe_dump({"create_driver": {"model": "create3"}}))
    with pytest.raises(team_mod.TeamFileError, match="base: create3"):
        team_mod.load_team(write(tmp_path, team_doc({}, parameters=["robot.yaml"])))


def test_shipped_mixed_team_file_is_valid():
    team = team_mod.load_team(team_mod._share_config_dir() / "lab_fake_mixed_team.yaml")
    assert [r.base for r in team.robots] == ["create2", "create3"]
