"""dhc_bringup.team: team files, validation errors naming the field, node specs."""
import pytest
import yaml

from dhc_bringup import team as team_mod


def write(tmp_path, doc, name="team.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


BASE = {"name": "t", "scenario": "vii-lab", "use_fake_hardware": True,
        "robots": [{"name": "r1", "start_pose": [0.0, -1.0, 1.57]},
                   {"name": "r2", "start_pose": [1.0, -1.0, 1.57],
                    "parameters": {"navigator": {"max_speed_mps": 0.1}}}]}


def test_valid_team_file_and_node_specs(tmp_path):
    params = tmp_path / "robot.yaml"
    params.write_text(yaml.safe_dump({"navigator": {"max_speed_mps": 0.2, "heading_kp": 3.0},
                                      "fake_world": {"seed": 7}}))
    team = team_mod.load_team(write(tmp_path, dict(BASE, parameters=["robot.yaml"])))
    assert team.robot_names == ["r1", "r2"]
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    assert specs[0].executable == "fake_world" and specs[0].parameters["seed"] == 7
    assert specs[0].parameters["start_poses"] == [0.0, -1.0, 1.57, 1.0, -1.0, 1.57]
    assert len(specs) == 1 + 2 * len(team_mod.ROBOT_NODES)
    nav = {s.namespace: s.parameters for s in specs if s.executable == "navigator"}
    assert nav["/r1"]["max_speed_mps"] == 0.2 and nav["/r2"]["max_speed_mps"] == 0.1   # override wins
    assert nav["/r2"]["heading_kp"] == 3.0 and nav["/r2"]["teammates"] == ["r1"]
    create = {s.namespace: s.parameters for s in specs if s.executable == "create_driver"}
    assert create["/r1"]["port"] == str((tmp_path / "run" / "dev" / "r1_create").resolve())
    auction = {s.namespace: s.parameters for s in specs if s.executable == "auction_coordinator"}
    assert auction["/r2"]["team_names"] == ["r1", "r2"] and auction["/r2"]["start_x"] == 1.0


def test_every_robot_gets_its_own_frame_prefix(tmp_path):
    """The frame-publishing nodes default to frame_prefix '<robot>/' (r1/odom, r2/odom, ...);
    a robot's own override wins; the other nodes get no frame_prefix parameter."""
    r2 = dict(BASE["robots"][1], parameters={"stereo_driver": {"frame_prefix": "left_robot/"}})
    r3 = {"name": "r3", "start_pose": [2.0, -1.0, 1.57], "base": "create3"}
    team = team_mod.load_team(write(tmp_path, dict(BASE, robots=[BASE["robots"][0], r2, r3])))
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    prefixes = {(s.namespace, s.executable): s.parameters["frame_prefix"] for s in specs
                if "frame_prefix" in s.parameters}
    assert prefixes == {("/r1", "create_driver"): "r1/", ("/r1", "stereo_driver"): "r1/",
                        ("/r2", "create_driver"): "r2/", ("/r2", "stereo_driver"): "left_robot/",
                        ("/r3", "create3_bridge"): "r3/", ("/r3", "stereo_driver"): "r3/"}
    assert set(team_mod.FRAME_NODES) == {"create_driver", "create3_bridge", "stereo_driver"}


def test_lifecycle_manager_option(tmp_path):
    r1 = dict(BASE["robots"][0], parameters={"lifecycle_manager": {"retry_period_s": 5.0}})
    doc = dict(BASE, lifecycle_manager=True, robots=[r1, BASE["robots"][1]])
    team = team_mod.load_team(write(tmp_path, doc))
    assert team.lifecycle_manager is True
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    assert len(specs) == 1 + 2 * (len(team_mod.ROBOT_NODES) + 1)
    managers = {s.namespace: s for s in specs if s.executable == "lifecycle_manager"}
    assert set(managers) == {"/r1", "/r2"} and managers["/r1"].package == "dhc_lifecycle_manager"
    assert managers["/r1"].parameters == {"retry_period_s": 5.0, "node_names": ["create_driver", "servo_driver"]}
    for s in specs:
        if s.executable in ("create_driver", "servo_driver"):
            assert s.parameters["autostart"] is False, s
    plain = team_mod.node_specs(team_mod.load_team(write(tmp_path, BASE, "plain.yaml")), tmp_path / "b", tmp_path / "r")
    assert not any(s.executable == "lifecycle_manager" for s in plain)
    assert all("autostart" not in s.parameters for s in plain)


def test_foxglove_key_starts_the_bridge_and_the_markers(tmp_path):
    assert team_mod.load_team(write(tmp_path, BASE, "off.yaml")).foxglove is None
    for value, want in ((True, {"host": "127.0.0.1", "port": 8765}),
                        ({"host": "0.0.0.0", "port": 9001}, {"host": "0.0.0.0", "port": 9001})):
        team = team_mod.load_team(write(tmp_path, dict(BASE, foxglove=value)))
        assert team.foxglove == want
        specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
        by_exe = {s.executable: s for s in specs}
        assert by_exe["mission_markers"].parameters["robot_names"] == ["r1", "r2"]
        bridge = by_exe["foxglove_bridge"].parameters
        assert bridge["host"] == want["host"] and bridge["port"] == want["port"]
        # every team topic advertised at start, latched ones marked
        assert "/r1/odom nav_msgs/msg/Odometry" in bridge["expected_topics"]
        assert "/mission/markers visualization_msgs/msg/MarkerArray latched" in bridge["expected_topics"]
        assert "/fake_world/landmarks dhc_interfaces/msg/LandmarkEstimateArray latched" in bridge["expected_topics"]
        assert "/r2/auction/task dhc_interfaces/msg/NavigationTask latched" in bridge["expected_topics"]


def test_params_file_paths_relative_to_the_run(tmp_path):
    run = tmp_path / "run"
    spec = team_mod.NodeSpec("pkg", "triangulation_kf", "triangulation_kf", "/r1",
                             {"bundle_path": str(run / "bundle"), "bias_file": "/elsewhere/b.yaml", "x": 1})
    path = team_mod.write_params_file(spec, run / "params" / "p.yaml", run_dir=run)
    assert yaml.safe_load(path.read_text()) == {"/r1/triangulation_kf": {"ros__parameters": {
        "bundle_path": "bundle", "bias_file": "/elsewhere/b.yaml", "x": 1}}}


def test_params_file_has_ros2_layout(tmp_path):
    spec = team_mod.NodeSpec("pkg", "navigator", "navigator", "/r1", {"a": 1.5})
    path = team_mod.write_params_file(spec, tmp_path / "p.yaml")
    assert yaml.safe_load(path.read_text()) == {"/r1/navigator": {"ros__parameters": {"a": 1.5}}}


@pytest.mark.parametrize("change,field", [
    ({"robots": []}, "robots"),
    ({"bogus": 1}, "bogus"),
    ({"bundle": "x"}, "scenario"),                       # both scenario and bundle
    ({"use_fake_hardware": "yes"}, "use_fake_hardware"),
    ({"lifecycle_manager": "yes"}, "lifecycle_manager"),
    ({"foxglove": "yes"}, "foxglove"),
    ({"foxglove": {"port": 70000}}, "foxglove.port"),
    ({"foxglove": {"host": ""}}, "foxglove.host"),
    ({"comm_range_m": -5}, "comm_range_m"),
    ({"parameters": ["missing.yaml"]}, "parameters[0]"),
    ({"robots": [{"name": "r1", "start_pose": [0, 0]}]}, "robots[0].start_pose"),
    ({"robots": [{"name": "1bad", "start_pose": [0, 0, 0]}]}, "robots[0].name"),
    ({"robots": [{"name": "r1", "start_pose": [0, 0, 0]}, {"name": "r1", "start_pose": [1, 0, 0]}]},
     "robots[1].name"),
    ({"robots": [{"name": "r1", "start_pose": [0, 0, 0], "parameters": {"nope": {}}}]},
     "robots[0].parameters.nope"),
])
def test_bad_team_files_name_the_field(tmp_path, change, field):
    with pytest.raises(team_mod.TeamFileError) as err:
        team_mod.load_team(write(tmp_path, dict(BASE, **change)))
    assert err.value.field == field


def test_unreadable_yaml(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("robots: [unclosed")
    with pytest.raises(team_mod.TeamFileError, match="invalid YAML"):
        team_mod.load_team(p)


@pytest.mark.parametrize("layout", ["ros2", "plain"])
def test_team_parameter_files_in_ros2_params_layout_or_plain(tmp_path, layout):
    values = {"navigator": {"max_speed_mps": 0.2}, "fake_world": {"seed": 7}}
    doc = ({f"/**/{k}": {"ros__parameters": v} for k, v in values.items()} if layout == "ros2" else values)
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(doc))
    team = team_mod.load_team(write(tmp_path, dict(BASE, parameters=["robot.yaml"])))
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    assert specs[0].parameters["seed"] == 7
    assert [s.parameters["max_speed_mps"] for s in specs if s.executable == "navigator"] == [0.2, 0.1]


@pytest.mark.parametrize("doc,field", [
    ({"/r1/navigator": {"ros__parameters": {"max_speed_mps": 0.2}}}, "parameters[0]./r1/navigator"),
    ({"/**": {"ros__parameters": {"use_sim_time": True}}}, "parameters[0]./**"),
    ({"/**/navigator": {"ros__parameters": {"a": 1}, "b": 2}}, "parameters[0]./**/navigator"),
])
def test_team_parameter_file_keys_that_are_not_one_node_are_refused(tmp_path, doc, field):
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(team_mod.TeamFileError) as err:
        team_mod.load_team(write(tmp_path, dict(BASE, parameters=["robot.yaml"])))
    assert err.value.field == field


def test_navigator_and_base_must_agree_on_stamped_cmd_vel(tmp_path):
    r1 = dict(BASE["robots"][0], parameters={"navigator": {"enable_stamped_cmd_vel": True}})
    team = team_mod.load_team(write(tmp_path, dict(BASE, robots=[r1, BASE["robots"][1]])))
    with pytest.raises(team_mod.TeamFileError, match="enable_stamped_cmd_vel differs between create_driver "
                                                     r"\(False\) and navigator \(True\)"):
        team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    r1["parameters"]["create_driver"] = {"enable_stamped_cmd_vel": True}
    team = team_mod.load_team(write(tmp_path, dict(BASE, robots=[r1, BASE["robots"][1]])))
    specs = team_mod.node_specs(team, tmp_path / "bundle", tmp_path / "run")
    assert {s.executable for s in specs if s.namespace == "/r1" and s.parameters.get("enable_stamped_cmd_vel")} \
        == {"navigator", "create_driver"}
