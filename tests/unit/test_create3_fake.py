"""dhc_hardware.create3.fake: kinematics, limits, timeout, hazards and faults of the fake Create 3."""
import math

import pytest

from dhc_hardware.create3 import HAZARD_BUMP, HAZARD_CLIFF, HAZARD_WHEEL_DROP, FakeCreate3


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def run(robot, clock, seconds, v=None, w=0.0, dt=0.02):
    for _ in range(int(round(seconds / dt))):
        if v is not None:
            robot.command(v, w)
        clock.t += dt
        robot.step()


def test_straight_line_with_acceleration_limit():
    clock = Clock()
    robot = FakeCreate3((1.0, 2.0, math.pi / 2), clock=clock)
    run(robot, clock, 0.1, v=0.2)
    assert robot.odometry()[3] == pytest.approx(0.09, abs=1e-9)      # 0.9 m/s^2 for 0.1 s
    run(robot, clock, 2.9, v=0.2)
    x, y, th = robot.pose()
    # 3 s at 0.2 m/s minus the ramp (0.2^2 / (2 * 0.9) = 0.0222 m lost)
    assert x == pytest.approx(1.0, abs=1e-9) and y == pytest.approx(2.0 + 0.6 - 0.0222, abs=1e-3)
    ox, oy, oth, v, w = robot.odometry()
    assert (ox, oy, oth) == pytest.approx((0.6 - 0.0222, 0.0, 0.0), abs=1e-3)   # robot's own odom frame
    assert v == pytest.approx(0.2)


def test_turning_in_place_and_on_an_arc():
    clock = Clock()
    robot = FakeCreate3(clock=clock, accel_limit_mps2=1e9)
    run(robot, clock, 1.0, v=0.0, w=1.0)
    assert robot.pose()[2] == pytest.approx(1.0, abs=1e-6)
    robot2 = FakeCreate3(clock=clock, accel_limit_mps2=1e9)
    run(robot2, clock, math.pi / 0.5, v=0.1, w=0.5)                  # half circle of radius 0.2 m
    x, y, th = robot2.pose()
    assert (x, y) == pytest.approx((0.0, 0.4), abs=2e-3) and abs(th) == pytest.approx(math.pi, abs=1e-2)


def test_wheel_speed_limit_and_robot_side_timeout():
    clock = Clock()
    robot = FakeCreate3(clock=clock)
    run(robot, clock, 1.0, v=1.0)
    assert robot.odometry()[3] == pytest.approx(0.306)
    robot.command(0.2, 0.0)
    run(robot, clock, 0.48)                                           # no more commands
    assert robot.odometry()[3] == pytest.approx(0.2)
    run(robot, clock, 0.5)                                            # 0.5 s timeout, then 0.9 m/s^2
    assert robot.odometry()[3] == pytest.approx(0.0) and robot.timeouts == 1


def test_cliff_and_wheel_drop_cut_the_motors_bump_blocks_forward():
    clock = Clock()
    robot = FakeCreate3(clock=clock)
    run(robot, clock, 1.0, v=0.2)
    robot.set_cliff(True)
    assert [h.type for h in robot.hazards()] == [HAZARD_CLIFF, HAZARD_CLIFF]
    x = robot.pose()[0]
    run(robot, clock, 1.0, v=0.2)
    assert robot.pose()[0] == pytest.approx(x) and robot.odometry()[3] == 0.0
    robot.set_cliff(False)
    robot.set_wheel_drop(True)
    assert {h.frame_id for h in robot.hazards()} == {"wheel_drop_left", "wheel_drop_right"}
    assert all(h.type == HAZARD_WHEEL_DROP for h in robot.hazards())
    run(robot, clock, 1.0, v=0.2)
    assert robot.pose()[0] == pytest.approx(x)
    robot.set_wheel_drop(False)
    robot.set_bump(True)
    assert all(h.type == HAZARD_BUMP for h in robot.hazards())
    run(robot, clock, 1.0, v=0.2)
    assert robot.pose()[0] == pytest.approx(x)
    run(robot, clock, 0.5, v=-0.1)                                    # backing off is allowed
    assert robot.pose()[0] < x - 0.02


def test_odom_stall_fault_and_battery_drain():
    clock = Clock()
    robot = FakeCreate3(clock=clock)
    robot.stall_odom(True)
    assert robot.odom_stalled
    run(robot, clock, 1.0, v=0.2)
    assert robot.pose()[0] > 0.1                                      # the robot itself keeps going
    robot.stall_odom(False)
    assert not robot.odom_stalled
    v0, _, q0, cap, p0, _ = robot.battery()
    run(robot, clock, 600.0, v=0.3, dt=0.25)
    v1, cur, q1, _, p1, _ = robot.battery()
    assert cap == 2.0 and q0 - q1 == pytest.approx(600 * 0.5 / 3600.0, rel=0.05) and p1 < p0 and v1 < v0
    assert cur < 0                                                    # discharging


def test_non_finite_command_is_ignored():
    clock = Clock()
    robot = FakeCreate3(clock=clock)
    robot.command(float("nan"), 0.0)
    run(robot, clock, 0.5)
    assert robot.pose() == (0.0, 0.0, 0.0) and robot.commands == 0
