"""dhc_hardware.create3.base: the Create 3 bridge's safety logic on a fake clock."""
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dhc_hardware.create3 import (CREATE3_MAX_ANGULAR_RADPS, HAZARD_BUMP, HAZARD_CLIFF, HAZARD_STALL,
                                  HAZARD_WHEEL_DROP, Create3Base, FakeCreate3, Hazard)
from dhc_hardware.errors import DeviceStateError, HardwareConfigError


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def make(**kw):
    clock, sent = Clock(), []
    base = Create3Base(lambda v, w: sent.append((v, w)), clock=clock, **kw)
    return base, clock, sent


def ready(**kw):
    """A bridge that has seen the robot stopped: state ok."""
    base, clock, sent = make(**kw)
    base.on_odometry(0, 0, 0, 0.0, 0.0)          # first odom: stop sent
    clock.t += 0.05
    base.on_odometry(0, 0, 0, 0.0, 0.0)          # shows the stop: confirmed
    assert base.status().state == "ok"
    sent.clear()
    return base, clock, sent


def test_commands_are_refused_until_the_robot_is_seen_stopped():
    base, clock, sent = make()
    assert base.status().state == "connecting"
    assert base.set_velocity(0.1, 0.0).reason == "connecting"
    base.on_odometry(0, 0, 0, 0.2, 0.0)                     # robot still moving (someone else drove it)
    assert sent[-1] == (0.0, 0.0) and base.status().state == "confirming stop"
    clock.t += 0.05
    base.on_odometry(0, 0, 0, 0.1, 0.0)
    assert base.set_velocity(0.1, 0.0).reason == "confirming stop"
    clock.t += 0.05
    base.on_odometry(0, 0, 0, 0.001, 0.0)
    st_ = base.status()
    assert st_.state == "ok" and st_.last_stop_confirm_s == pytest.approx(0.1)
    res = base.set_velocity(0.1, 0.2)
    assert res.sent and sent[-1] == (0.1, 0.2)


def test_speeds_are_clamped_to_the_create3_limits_keeping_the_curvature():
    base, clock, sent = ready(max_speed_mps=0.3)
    res = base.set_velocity(5.0, 0.0)
    assert res.clamped and sent[-1] == (pytest.approx(0.3), pytest.approx(0.0))
    res = base.set_velocity(0.3, 1.0)                         # right wheel 0.4165 m/s > 0.306
    v, w = sent[-1]
    assert res.clamped and max(abs(v + w * 0.1165), abs(v - w * 0.1165)) == pytest.approx(0.306)
    assert w / v == pytest.approx(1.0 / 0.3)                  # same curvature
    base.set_velocity(0.0, 10.0)
    assert abs(sent[-1][1]) <= CREATE3_MAX_ANGULAR_RADPS + 1e-9
    with pytest.raises(HardwareConfigError, match="max_speed_mps"):
        make(max_speed_mps=0.5)


@given(st.floats(-3, 3), st.floats(-20, 20))
def test_clamped_commands_never_exceed_a_wheel_limit(v, w):
    base, _, _ = make()
    cv, cw, _ = base.clamp(v, w)
    assert abs(cv) <= 0.3 + 1e-9 and abs(cw) <= CREATE3_MAX_ANGULAR_RADPS + 1e-9
    assert max(abs(cv + cw * 0.1165), abs(cv - cw * 0.1165)) <= 0.306 + 1e-9


def test_non_finite_command_is_rejected_with_a_stop():
    base, clock, sent = ready()
    base.set_velocity(0.2, 0.0)
    res = base.set_velocity(math.nan, 0.0)
    assert res.reason == "non-finite command rejected" and sent[-1] == (0.0, 0.0)
    assert base.status().commands_rejected == 1


def test_deadman_sends_one_stop_when_commands_go_silent():
    base, clock, sent = ready(deadman_timeout_s=0.2)
    base.set_velocity(0.2, 0.0)
    clock.t += 0.15
    base.tick()
    assert sent[-1] == (0.2, 0.0)
    clock.t += 0.1
    base.on_odometry(0, 0, 0, 0.2, 0.0)
    base.tick()
    assert sent[-1] == (0.0, 0.0) and base.status().deadman_stops == 1
    n = len(sent)
    clock.t += 1.0
    base.on_odometry(0, 0, 0, 0.0, 0.0)
    base.tick()
    assert len(sent) == n                                     # one stop, not a stream of them


@pytest.mark.parametrize("hazard,reason", [(HAZARD_CLIFF, "cliff"), (HAZARD_WHEEL_DROP, "wheel drop")])
def test_cliff_or_wheel_drop_latches_until_resume_safe(hazard, reason):
    base, clock, sent = ready()
    base.set_velocity(0.2, 0.0)
    base.on_hazards([Hazard(hazard, "cliff_front_left" if hazard == HAZARD_CLIFF else "wheel_drop_left")])
    st_ = base.status()
    assert sent[-1] == (0.0, 0.0) and st_.state == "hazard" and st_.stop_reason == reason
    assert base.set_velocity(0.2, 0.0).reason == f"hazard: {reason}"
    with pytest.raises(DeviceStateError, match=reason):
        base.resume_safe()                                    # still reported
    base.on_hazards([])
    clock.t += 0.05
    base.on_odometry(0, 0, 0, 0.0, 0.0)
    assert base.status().state == "hazard"                    # cleared hazards do not un-latch by themselves
    base.resume_safe()
    assert base.status().state == "confirming stop"
    clock.t += 0.05
    base.on_odometry(0, 0, 0, 0.0, 0.0)
    assert base.status().state == "ok" and base.set_velocity(0.2, 0.0).sent


def test_kidnap_latches_like_a_wheel_drop_and_auto_resume_clears_it():
    base, clock, sent = ready(auto_resume_safe=True, auto_resume_delay_s=0.5)
    base.on_kidnap(True)
    assert base.status().stop_reason == "kidnap"
    base.on_kidnap(False)
    base.tick()
    clock.t += 0.3
    base.on_odometry(0, 0, 0, 0.0, 0.0)
    base.tick()
    assert base.status().state == "hazard"
    clock.t += 0.3
    base.on_odometry(0, 0, 0, 0.0, 0.0)
    base.tick()
    assert base.status().auto_resumes == 1 and base.status().state == "confirming stop"
    clock.t += 0.02
    base.on_odometry(0, 0, 0, 0.0, 0.0)
    assert base.status().state == "ok"


def test_bumps_and_stalls_are_reported_but_do_not_latch():
    base, clock, sent = ready()
    base.on_hazards([Hazard(HAZARD_BUMP, "bump_front_left"), Hazard(HAZARD_STALL, "base_link")])
    st_ = base.status()
    assert st_.state == "ok" and st_.bumps == (True, False) and st_.active_hazards == ("bump", "stall")
    assert base.set_velocity(0.1, 0.0).sent
    base.on_hazards([Hazard(HAZARD_BUMP, "bump_front_center")])
    assert base.status().bumps == (True, True)


def test_cliff_frames_map_to_the_create2_cliff_sensors():
    base, _, _ = ready()
    base.on_hazards([Hazard(HAZARD_CLIFF, "cliff_side_left"), Hazard(HAZARD_CLIFF, "cliff_front_right")])
    assert base.status().cliffs == (True, False, True, False)


def test_odom_stall_stops_the_robot_and_refuses_commands_until_odom_shows_it_stopped():
    base, clock, sent = ready(feedback_timeout_s=0.5)
    base.set_velocity(0.2, 0.0)
    clock.t += 0.4
    base.tick()
    assert base.status().state == "ok"
    clock.t += 0.2                                            # 0.6 s without odom
    base.set_velocity(0.2, 0.0)
    base.tick()
    st_ = base.status()
    assert st_.state == "no feedback" and st_.stop_reason == "no feedback" and sent[-1] == (0.0, 0.0)
    assert base.set_velocity(0.2, 0.0).reason == "no feedback"
    n = len(sent)
    clock.t += 0.11
    base.tick()
    assert len(sent) == n + 1 and sent[-1] == (0.0, 0.0)      # repeated: the robot listens best effort
    base.on_odometry(0.1, 0, 0, 0.15, 0.0)                    # back, still decelerating
    assert base.status().state == "confirming stop" and sent[-1] == (0.0, 0.0)
    clock.t += 0.05
    base.on_odometry(0.1, 0, 0, 0.0, 0.0)
    assert base.status().state == "ok" and base.status().feedback_losses == 1


def test_close_sends_a_last_stop_and_refuses_commands():
    base, clock, sent = ready()
    base.set_velocity(0.2, 0.0)
    base.close()
    assert sent[-1] == (0.0, 0.0) and base.status().state == "closed"
    n = len(sent)
    assert not base.set_velocity(0.2, 0.0).sent and len(sent) == n


def test_bridge_logic_drives_the_fake_robot_and_stops_it_on_a_cliff():
    """Create3Base against FakeCreate3 (both on one fake clock): stopping distance after a cliff."""
    clock = Clock()
    robot = FakeCreate3((0.0, 0.0, 0.0), clock=clock)
    base = Create3Base(robot.command, clock=clock)
    for _ in range(200):                                       # 4 s at 50 Hz
        clock.t += 0.02
        base.on_odometry(*robot.odometry())
        base.on_hazards(robot.hazards())
        base.set_velocity(0.25, 0.0)
        base.tick()
    x0 = robot.pose()[0]
    assert robot.odometry()[3] == pytest.approx(0.25, abs=1e-6) and x0 > 0.7
    robot.set_cliff(True)
    base.on_hazards(robot.hazards())
    assert base.status().state == "hazard"
    for _ in range(50):
        clock.t += 0.02
        base.on_odometry(*robot.odometry())
        base.set_velocity(0.25, 0.0)                          # the navigator keeps asking
        base.tick()
    assert robot.pose()[0] == pytest.approx(x0, abs=1e-9)    # motors cut at once


def test_reconfigure_changes_the_limits_at_run_time_and_validates_them():
    base, clock, sent = ready(max_speed_mps=0.3)
    base.reconfigure(max_speed_mps=0.1, deadman_timeout_s=0.5)
    assert base.set_velocity(5.0, 0.0).clamped and sent[-1] == (pytest.approx(0.1), pytest.approx(0.0))
    for bad in ({"max_speed_mps": 0.5}, {"deadman_timeout_s": 0.0}, {"auto_resume_safe": 1},
                {"max_speed_mps": 0.2, "wheel_base_m": 0.3}):
        with pytest.raises(HardwareConfigError):
            base.reconfigure(**bad)
    assert base.max_speed_mps == 0.1 and base.deadman_timeout_s == 0.5    # nothing of a refused set applied
