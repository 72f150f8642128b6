"""The headless fake-hardware mission of §VII over real DDS (dhc-mission), and its failure paths."""
import json
import math
import os
import subprocess

import pytest
import yaml
from scipy import stats

from rosutil import ROOT, spin_until

TEAM = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "config" / "lab_fake_team.yaml"
NEES_999 = stats.chi2.ppf(0.999, 3)


def mission_command(team, run_dir, *extra):
    from rosutil import node_executable
    return [str(node_executable("dhc_bringup", "dhc-mission")), "--team", str(team),
            "--run-dir", str(run_dir), "--time-limit", "280", *extra]


def run_mission(team, run_dir, *extra, timeout=420):
    proc = subprocess.run(mission_command(team, run_dir, *extra), capture_output=True, text=True,
                          timeout=timeout, env=os.environ.copy())
    summary = run_dir / "summary.json"
    return proc, (json.loads(summary.read_text()) if summary.exists() else None)


def team_file(tmp_path, **changes):
    doc = yaml.safe_load(TEAM.read_text())
    doc["parameters"] = [str(TEAM.parent / p) for p in doc["parameters"]]
    doc.update(changes)
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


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
    from dhc_bringup import team as team_mod
    from dhc_bringup.launcher import Supervisor
    from dhc_bringup.mission_setup import ensure_bundle, ensure_fake_bias
    from dhc_interfaces.msg import CreateHazards
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String
    import rclpy
    run = tmp_path / "run"
    run.mkdir()
    team = team_mod.load_team(TEAM)
    bundle = ensure_bundle(team, run)
    specs = team_mod.node_specs(team, bundle, run)
    specs = team_mod.node_specs(team, bundle, run, extra=ensure_fake_bias(specs, run))
    sup = Supervisor(specs, run).start()
    rclpy.init()
    node = rclpy.create_node("hazard_test")
    try:
        hz, poses = [], []
        node.create_subscription(CreateHazards, "/r1/hazards", hz.append, 10)
        node.create_subscription(PoseStamped, "/r1/fake/base_truth", poses.append, 10)
        fault = node.create_publisher(String, "/fake_world/fault", 10)
        start = None
        assert spin_until(node, lambda: len(poses) > 0, 60)
        start = poses[-1].pose.position
        # wait until r1 is driving its mission
        assert spin_until(node, lambda: math.dist((start.x, start.y), (poses[-1].pose.position.x,
                                                                        poses[-1].pose.position.y)) > 0.05, 90)
        for _ in range(5):
            fault.publish(String(data="r1 wheel_drop 1"))
            spin_until(node, lambda: False, 0.1)
        assert spin_until(node, lambda: hz and hz[-1].oi_mode == CreateHazards.OI_MODE_PASSIVE, 10)
        assert "wheel" in hz[-1].stop_reason
        spin_until(node, lambda: False, 0.5)
        p0 = poses[-1].pose.position
        spin_until(node, lambda: False, 3.0)
        p1 = poses[-1].pose.position
        assert math.dist((p0.x, p0.y), (p1.x, p1.y)) < 0.005       # r1 stays stopped
        assert sorted(sup.alive()) == sorted(n.label for n in sup.nodes)   # nothing crashed
        assert "Create stopped" in (run / "logs" / "r1__create_driver.log").read_text()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        codes = sup.stop()
    assert all(c == 0 for c in codes.values()), codes
