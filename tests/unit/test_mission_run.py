"""dhc-mission without ROS: invalid input is refused before any node starts, with a summary."""
import json

import pytest
import yaml

from dhc_bringup import mission

TEAM = {"name": "t", "scenario": "vii-lab", "use_fake_hardware": True, "parameters": ["robot.yaml"],
        "robots": [{"name": "r1", "start_pose": [-0.35, 0.95, -1.5708]},
                   {"name": "r2", "start_pose": [0.35, 0.95, -1.5708]}]}


def write_team(tmp_path, **changes):
    doc = dict(TEAM, **changes)
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("changes,fragment", [
    ({"scenario": "no-such-scenario"}, "scenario"),
    ({"robots": [{"name": "r1", "start_pose": [0.05, 0.0, 0.0]}]}, "robots[0].start_pose"),   # on the red ball
    ({"robots": [{"name": "r1", "start_pose": [-0.35, 0.95, 0.0]},
                 {"name": "r2", "start_pose": [-0.30, 0.95, 0.0]}]}, "robots[1].start_pose"),
    ({"bogus": 1}, "bogus: unknown key"),
])
def test_invalid_input_exits_2_with_a_summary_and_no_node(tmp_path, changes, fragment):
    run = tmp_path / "run"
    code, summary = mission.run_mission(write_team(tmp_path, **changes), run, time_limit_s=60)
    assert code == mission.EXIT_INVALID
    on_disk = json.loads((run / "summary.json").read_text())
    assert on_disk == summary
    assert summary["completed"] is False and fragment in summary["reason"]
    assert summary["phase"] == "setup"
    assert not (run / "logs").exists()                         # nothing was started


def test_kill_names_an_unknown_robot(tmp_path):
    code, summary = mission.run_mission(write_team(tmp_path), tmp_path / "run", kill=("r9", 3.0))
    assert code == mission.EXIT_INVALID and "r9" in summary["reason"]


@pytest.mark.parametrize("text,expected", [("r2@12", ("r2", 12.0)), ("r1@0", ("r1", 0.0)), ("r3@busy", ("r3", "busy"))])
def test_parse_kill(text, expected):
    assert mission.parse_kill(text) == expected


@pytest.mark.parametrize("text", ["r2", "@3", "r2@", "r2@-1", "r2@soon", "r2@nan"])
def test_parse_kill_rejects(text):
    with pytest.raises(ValueError, match="ROBOT@SECONDS"):
        mission.parse_kill(text)


def test_teardown_reserve_is_bounded():
    assert mission.teardown_reserve(20) == 10.0
    assert mission.teardown_reserve(100) == 20.0
    assert mission.teardown_reserve(1000) == 45.0
