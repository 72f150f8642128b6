"""dhc_navigation.controller: PID waypoint tracking with a potential field (pure Python)."""
import math

import numpy as np
import pytest

from dhc_navigation.controller import ControllerParams, Pid, WaypointController, wrap_angle


def simulate(ctrl, pose, goal, obstacles=(), dt=0.05, steps=2000):
    """Unicycle kinematics driven by the controller; returns (poses, reached)."""
    x, y, th = pose
    poses = [(x, y, th)]
    for _ in range(steps):
        v, w, reached = ctrl.command((x, y, th), goal, dt, obstacles)
        if reached:
            return np.array(poses), True
        x += v * math.cos(th) * dt
        y += v * math.sin(th) * dt
        th = wrap_angle(th + w * dt)
        poses.append((x, y, th))
    return np.array(poses), False


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)


def test_pid_clamps_and_freezes_integral_when_saturated():
    pid = Pid(kp=1.0, ki=10.0, limit=1.0)
    for _ in range(100):
        out = pid(5.0, 0.1)
    assert out == 1.0
    assert pid.integral == 0.0          # never integrated while saturated


@pytest.mark.parametrize("start,goal", [((0, 0, 0), (1.0, 0.0)), ((0, 0, math.pi), (1.0, 0.5)),
                                        ((0.3, -0.2, 1.0), (-0.4, 0.6))])
def test_reaches_waypoint_within_tolerance_and_speed_limits(start, goal):
    ctrl = WaypointController(ControllerParams(max_speed=0.2, max_turn_rate=1.5, position_tolerance=0.02))
    poses, reached = simulate(ctrl, start, goal)
    assert reached
    assert math.dist(poses[-1][:2], goal) <= 0.02 + 0.2 * 0.05
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.2 * 0.05 + 1e-12


def test_potential_field_keeps_clear_of_an_obstacle_on_the_straight_line():
    p = ControllerParams(max_speed=0.2, position_tolerance=0.02, robot_radius=0.17,
                         repulsion_gain=0.02, repulsion_distance=0.15)
    ctrl = WaypointController(p)
    obstacle = np.array([[0.5, 0.01, 0.05]])
    poses, reached = simulate(ctrl, (0.0, 0.0, 0.0), (1.0, 0.0), obstacle)
    assert reached
    clearance = np.linalg.norm(poses[:, :2] - obstacle[0, :2], axis=1) - 0.05 - 0.17
    assert clearance.min() > 0.0        # never touches the landmark
    # without the field the robot would drive straight through it
    free = WaypointController(ControllerParams(max_speed=0.2, position_tolerance=0.02, repulsion_gain=0.0))
    poses_free, _ = simulate(free, (0.0, 0.0, 0.0), (1.0, 0.0))
    assert (np.linalg.norm(poses_free[:, :2] - obstacle[0, :2], axis=1) - 0.22).min() < 0


def test_obstacle_containing_the_goal_is_ignored():
    ctrl = WaypointController(ControllerParams(position_tolerance=0.02))
    _, reached = simulate(ctrl, (0.0, 0.0, 0.0), (0.5, 0.0), np.array([[0.55, 0.0, 0.1]]))
    assert reached


def test_turns_in_place_before_driving_backwards():
    ctrl = WaypointController(ControllerParams())
    v, w, _ = ctrl.command((0.0, 0.0, 0.0), (-1.0, 0.0), 0.05)
    assert v == pytest.approx(0.0, abs=1e-12) and abs(w) > 0


@pytest.mark.parametrize("field,value", [("max_speed", 0.0), ("robot_radius", -1.0),
                                         ("heading_kp", float("nan"))])
def test_bad_parameters_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        ControllerParams(**{field: value})


def test_obstacle_dead_ahead_is_bypassed():
    """A robot-sized obstacle exactly on the line to the goal: no local-minimum trap."""
    p = ControllerParams(max_speed=0.2, position_tolerance=0.02, robot_radius=0.17,
                         repulsion_gain=0.02, repulsion_distance=0.15)
    obstacle = np.array([[0.6, 0.0, 0.17]])
    poses, reached = simulate(WaypointController(p), (0.0, 0.0, 0.0), (1.2, 0.0), obstacle, steps=4000)
    assert reached
    clearance = np.linalg.norm(poses[:, :2] - obstacle[0, :2], axis=1) - 0.34
    assert clearance.min() > 0.0


# --- SettleTimer: the pan servo must be on target continuously before a capture ---------------

def test_settle_timer_counts_from_first_on_target_reading():
    from dhc_navigation.controller import SettleTimer
    t = SettleTimer(0.2)
    # a slow servo: 0.5 s to arrive; arrival must not trigger an immediate capture
    assert [t.update(False, x) for x in (0.0, 0.1, 0.3, 0.5)] == [False] * 4
    assert t.update(True, 0.55) is False
    assert t.update(True, 0.70) is False
    assert t.update(True, 0.76) is True
    assert t.since == 0.55


def test_settle_timer_restarts_when_the_condition_breaks():
    from dhc_navigation.controller import SettleTimer
    t = SettleTimer(0.2)
    assert t.update(True, 0.0) is False
    assert t.update(False, 0.15) is False           # overshoot: off target again
    assert t.update(True, 0.25) is False
    assert t.update(True, 0.40) is False
    assert t.update(True, 0.45) is True
    t.reset()
    assert t.update(True, 0.5) is False and t.since == 0.5


def test_settle_timer_zero_and_invalid():
    from dhc_navigation.controller import SettleTimer
    assert SettleTimer(0.0).update(True, 3.0) is True
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="settle_s"):
            SettleTimer(bad)


def test_distance_counter_ignores_noise_of_a_standing_robot_and_sums_motion():
    from dhc_navigation.controller import DistanceCounter
    rng = np.random.default_rng(0)
    odo = DistanceCounter(step_m=0.02)
    for _ in range(5000):                                   # 100 s standing at 50 Hz, 1 mm noise
        odo.update(rng.normal(0.0, 0.001, 2), moving=False)
    assert odo.distance == 0.0
    x = np.linspace(0.0, 1.0, 201)                           # 1 m straight while commanded
    for xi in x:
        odo.update([xi + rng.normal(0, 0.001), rng.normal(0, 0.001)], moving=True)
    odo.update([1.0, 0.0], moving=False)                     # motion ends: the last piece counts
    assert abs(odo.distance - 1.0) < 0.01
    for _ in range(1000):
        odo.update([1.0 + rng.normal(0, 0.001), rng.normal(0, 0.001)], moving=False)
    assert abs(odo.distance - 1.0) < 0.01


def test_pose_predictor_integrates_the_commands_sent_since_the_stamp():
    from dhc_navigation.controller import PosePredictor
    pred = PosePredictor(max_age_s=1.0)
    assert pred.predict(0.0) is None
    pred.command(9.0, 0.0, 0.0)
    pred.measured(10.0, (1.0, 2.0, 0.0))
    assert pred.predict(10.0) == (1.0, 2.0, 0.0)
    pred.command(10.1, 0.2, 0.0)                       # drive straight from t = 10.1
    x, y, th = pred.predict(10.6)
    assert (x, y, th) == pytest.approx((1.0 + 0.2 * 0.5, 2.0, 0.0))
    pred.command(10.6, 0.0, 1.0)                       # then turn in place at 1 rad/s
    x, y, th = pred.predict(10.9)
    assert (x, y, th) == pytest.approx((1.1, 2.0, 0.3))
    pred.command(10.9, 0.1, 0.5)                       # an arc: radius 0.2 m
    x, y, th = pred.predict(11.0)
    r, a0, a1 = 0.2, 0.3, 0.35
    assert (x, y, th) == pytest.approx((1.1 + r * (math.sin(a1) - math.sin(a0)),
                                        2.0 - r * (math.cos(a1) - math.cos(a0)), a1))
    assert pred.predict(10.99) is not None and pred.predict(11.2) is None      # older than 1 s
    pred.measured(9.5, (5.0, 5.0, 0.0))                # an older pose arriving late is ignored
    assert pred.age(11.0) == pytest.approx(1.0)


def test_latency_compensated_control_converges_where_the_delayed_loop_oscillates():
    """Heading loop with 1 s of mocap delay (a loaded machine): closed on the stale pose it does
    not reach the waypoint within the navigator's 15 s waypoint timeout (it oscillates and
    circles, 29 s); on the predicted pose it reaches it in 6 s, as with no delay."""
    from dhc_navigation.controller import PosePredictor

    def run(compensate, delay_s=1.0, dt=0.05, steps=300):
        ctrl = WaypointController(ControllerParams(max_speed=0.25, max_turn_rate=1.2, position_tolerance=0.03))
        pred = PosePredictor(max_age_s=2.0)
        x, y, th, t = 0.0, 0.0, math.pi / 2, 0.0
        history = [(t, (x, y, th))]
        for _ in range(steps):
            stamp, seen = next(h for h in reversed(history) if h[0] <= t - delay_s) if t >= delay_s else history[0]
            pred.measured(stamp, seen)
            pose = pred.predict(t) if compensate else seen
            v, w, reached = ctrl.command(pose, (1.0, 0.0), dt)
            if reached and math.dist((x, y), (1.0, 0.0)) <= 0.05:
                return True
            pred.command(t, v, w)
            x += v * math.cos(th) * dt
            y += v * math.sin(th) * dt
            th = wrap_angle(th + w * dt)
            t += dt
            history.append((t, (x, y, th)))
        return False

    assert run(compensate=True)
    assert not run(compensate=False)
