"""The §VII lab mission on fake hardware with a mixed team: r1 a Create 2 (create_driver on the
simulated Create's pty), r2 a Create 3 (create3_bridge to the fake world's fake Create 3)."""
import pytest

from missionutil import MIXED_TEAM, NEES_999, run_mission, wheel_drop_mid_mission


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
    from dhc_interfaces.msg import CreateHazards
    r = wheel_drop_mid_mission(MIXED_TEAM, "r2", "create3_bridge", tmp_path / "run")
    last = r.hazards[-1]
    assert last.oi_mode == CreateHazards.OI_MODE_PASSIVE
    assert last.stop_reason == "wheel drop" and last.wheel_drop_left and last.wheel_drop_right
    assert r.drift_m < 0.005                                    # r2 stays stopped
    assert r.all_alive                                          # nothing crashed
    assert "Create 3 stopped: wheel drop" in r.log
    assert all(c == 0 for c in r.exit_codes.values()), r.exit_codes
