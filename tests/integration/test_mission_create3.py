"""The §VII lab mission on fake hardware with a mixed team: r1 a Create 2 (create_driver on the
simulated Create's pty), r2 a Create 3 (create3_bridge to the fake world's fake Create 3)."""
import pytest

from rosutil import ROOT
from test_mission import NEES_999, run_mission

MIXED_TEAM = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "config" / "lab_fake_mixed_team.yaml"


@pytest.mark.slow
def test_mixed_create2_create3_team_completes_the_lab_mission(ros_domain, tmp_path):
    proc, s = run_mission(MIXED_TEAM, tmp_path / "run")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert s["completed"] is True
    print(f"mixed team: mission {s['mission_time_s']:.1f} s, distance {s['distance_per_robot_m']}, "
          f"observations {s['observations_per_robot']}, mean error {s['mean_error_m'] * 1e3:.1f} mm")
    rows = s["landmarks"]
    observed = [r for r in rows if r["observations"] > 0]
    assert len(observed) >= 7, rows
    for r in observed:
        assert r["nees"] < NEES_999, r
    assert s["mean_error_m"] <= 0.03
    sensed = {r for c in s["clusters"] for r in c["sensed_by"]}
    assert sensed == {"r1", "r2"}                      # the Create 3 did its share of the work
    assert s["distance_per_robot_m"]["r2"] > 0.3
    assert s["node_deaths"] == []
    assert {k: v for k, v in s["exit_codes"].items() if v != 0} == {}
    logs = tmp_path / "run" / "logs"
    assert (logs / "r2__create3_bridge.log").exists() and not (logs / "r2__create_driver.log").exists()
    assert (logs / "r1__create_driver.log").exists()


def test_wheel_drop_stops_the_create3_mid_mission_without_crashing_any_node(ros_domain, tmp_path):
    """As test_mission.test_wheel_drop_stops_one_robot_without_crashing_any_node, on the Create 3."""
    import math

    import rclpy
    from dhc_bringup import team as team_mod
    from dhc_bringup.launcher import Supervisor
    from dhc_bringup.mission_setup import ensure_bundle, ensure_fake_bias
    from dhc_interfaces.msg import CreateHazards
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String

    from rosutil import spin_until
    run = tmp_path / "run"
    run.mkdir()
    team = team_mod.load_team(MIXED_TEAM)
    bundle = ensure_bundle(team, run)
    specs = team_mod.node_specs(team, bundle, run)
    specs = team_mod.node_specs(team, bundle, run, extra=ensure_fake_bias(specs, run))
    sup = Supervisor(specs, run).start()
    rclpy.init()
    node = rclpy.create_node("hazard_test")
    try:
        hz, poses = [], []
        node.create_subscription(CreateHazards, "/r2/hazards", hz.append, 10)
        node.create_subscription(PoseStamped, "/r2/fake/base_truth", poses.append, 10)
        fault = node.create_publisher(String, "/fake_world/fault", 10)
        assert spin_until(node, lambda: len(poses) > 0, 60)
        start = poses[-1].pose.position
        assert spin_until(node, lambda: math.dist((start.x, start.y), (poses[-1].pose.position.x,
                                                                        poses[-1].pose.position.y)) > 0.05, 90)
        for _ in range(5):
            fault.publish(String(data="r2 wheel_drop 1"))
            spin_until(node, lambda: False, 0.1)
        assert spin_until(node, lambda: hz and hz[-1].oi_mode == CreateHazards.OI_MODE_PASSIVE, 10)
        assert hz[-1].stop_reason == "wheel drop" and hz[-1].wheel_drop_left and hz[-1].wheel_drop_right
        spin_until(node, lambda: False, 0.5)
        p0 = poses[-1].pose.position
        spin_until(node, lambda: False, 3.0)
        p1 = poses[-1].pose.position
        assert math.dist((p0.x, p0.y), (p1.x, p1.y)) < 0.005       # r2 stays stopped
        assert sorted(sup.alive()) == sorted(n.label for n in sup.nodes)   # nothing crashed
        assert "Create 3 stopped: wheel drop" in (run / "logs" / "r2__create3_bridge.log").read_text()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        codes = sup.stop()
    assert all(c == 0 for c in codes.values()), codes
