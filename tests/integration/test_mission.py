"""The headless fake-hardware mission of §VII over real DDS (dhc-mission), and its failure paths."""
import json
import subprocess

import pytest
import yaml

from missionutil import (LAB_TEAM as TEAM, NEES_999, check_replays, mission_command, replay_every_robot, run_mission,
                         team_file, wheel_drop_mid_mission)


@pytest.mark.slow
def test_full_mission_on_fake_hardware(ros_domain, tmp_path):
    proc, s = run_mission(TEAM, tmp_path / "run")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert s["completed"] is True
    rows = s["landmarks"]
    assert len(rows) == 8
    observed = [r for r in rows if r["observations"] > 0]
    assert len(observed) >= 7, rows                      # at most one ball lost to crowding
    for r in observed:
        assert r["nees"] < NEES_999, r                   # consistent with the filter covariance
        assert r["error_m"] <= r["bound_3sigma_m"] * 2, r
    assert s["mean_error_m"] <= 0.03
    for c in s["clusters"]:
        assert len(c["sensed_by"]) == 1, c                # every cluster by exactly one robot
    assert {r for c in s["clusters"] for r in c["sensed_by"]} <= {"r1", "r2"}
    assert s["node_deaths"] == []
    assert {k: v for k, v in s["exit_codes"].items() if v != 0} == {}
    assert s["total_distance_m"] > 1.0 and s["mission_time_s"] < 300
    for png in ("paths.png", "error_vs_observations.png"):
        assert (tmp_path / "run" / png).stat().st_size > 10_000
    assert "mean error" in proc.stdout and "cluster 0" in proc.stdout
    check_replays(replay_every_robot(tmp_path / "run", ["r1", "r2"]))


@pytest.mark.slow
def test_robot_failure_other_robot_finishes(ros_domain, tmp_path):
    """Kill r2 mid-mission: after the release timeout r1 senses r2's cluster too."""
    proc, s = run_mission(TEAM, tmp_path / "run", "--kill", "r2@8")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert s["completed"] is True and s["killed_robots"] == ["r2"]
    assert all(c["sensed_by"] for c in s["clusters"])
    assert any("r1" in c["sensed_by"] and "r2" not in c["sensed_by"] for c in s["clusters"])
    assert {d["node"].split("/")[1] for d in s["node_deaths"]} == {"r2"}
    assert {k: v for k, v in s["exit_codes"].items() if v != 0 and not k.startswith("/r2/")} == {}
    check_replays(replay_every_robot(tmp_path / "run", ["r1", "r2"]))


def test_tampered_bundle_refuses_to_start(ros_domain, tmp_path):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    bundle = tmp_path / "bundle"
    build_bundle(load_scenario("vii-lab"), bundle, workers=1, progress=False)
    manifest = bundle / "manifest.json"
    doc = json.loads(manifest.read_text())
    doc["landmarks"][0]["mean"][0] += 0.5            # moved a ball without re-planning
    manifest.write_text(json.dumps(doc))
    team = team_file(tmp_path, bundle=str(bundle))
    team_doc = yaml.safe_load(team.read_text())
    del team_doc["scenario"]
    team.write_text(yaml.safe_dump(team_doc))
    proc = subprocess.run(mission_command(team, tmp_path / "run"), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "manifest.json" in proc.stderr
    assert not (tmp_path / "run" / "logs").exists()         # no node was started


def test_wheel_drop_stops_one_robot_without_crashing_any_node(ros_domain, tmp_path):
    """A wheel drop on r1 mid-mission: Passive reported, r1 stops, every node keeps running."""
    from dhc_interfaces.msg import CreateHazards
    r = wheel_drop_mid_mission(TEAM, "r1", "create_driver", tmp_path / "run")
    assert r.hazards[-1].oi_mode == CreateHazards.OI_MODE_PASSIVE
    assert "wheel" in r.hazards[-1].stop_reason
    assert r.drift_m < 0.005                                    # r1 stays stopped
    assert r.all_alive                                          # nothing crashed
    assert "Create stopped" in r.log
    assert all(c == 0 for c in r.exit_codes.values()), r.exit_codes
