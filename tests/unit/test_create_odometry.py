"""Create odometry: encoder roll-over, kinematics vs closed forms, covariance."""
import math

import pytest
from hypothesis import given, settings, strategies as st

from dhc_hardware.create.odometry import (MM_PER_COUNT, Create1HeadingOdometry,
                                          DistanceAngleOdometry, EncoderOdometry, encoder_delta,
                                          truncated_angle_bounds_deg, wrap_angle)
from dhc_hardware.errors import HardwareConfigError

DET = settings(derandomize=True, max_examples=200, deadline=None)


def _wrap16(c):
    return ((c + 0x8000) & 0xFFFF) - 0x8000


def test_mm_per_count_constant():
    assert MM_PER_COUNT == pytest.approx(math.pi * 72.0 / 508.8)
    assert MM_PER_COUNT == pytest.approx(0.44456, abs=1e-5)


@DET
@given(st.integers(-32768, 32767), st.integers(-20000, 20000))
def test_encoder_delta_rollover(start, delta):
    assert encoder_delta(_wrap16(start + delta), start) == delta
    # the same holds for unsigned readings of the same counters
    assert encoder_delta((start + delta) & 0xFFFF, start & 0xFFFF) == delta


def test_straight_line_across_rollover():
    odo = EncoderOdometry()
    counts = 32000
    t = 0.0
    odo.update(counts, counts, t)
    for _ in range(100):  # 100 x 30 counts = 3000 counts, crossing +32767 -> -32768
        counts += 30
        t += 0.015
        est = odo.update(_wrap16(counts), _wrap16(counts), t)
    assert est.x_m == pytest.approx(3000 * MM_PER_COUNT * 1e-3, rel=1e-12)
    assert est.y_m == pytest.approx(0.0, abs=1e-12) and est.theta_rad == 0.0
    assert est.v_mps == pytest.approx(30 * MM_PER_COUNT * 1e-3 / 0.015, rel=1e-9)
    assert est.distance_m == pytest.approx(est.x_m)


def test_spin_in_place_quarter_turn():
    odo = EncoderOdometry()
    odo.update(0, 0, 0.0)
    # right +d, left -d: dtheta = 2 d / 0.235 -> d = pi/2 * 0.235 / 2 for 90 deg
    counts = round(math.pi / 2 * 0.235 / 2 / (MM_PER_COUNT * 1e-3))
    est = None
    for k in range(1, 11):
        est = odo.update(-(counts * k // 10), counts * k // 10, 0.015 * k)
    assert est.theta_rad == pytest.approx(math.pi / 2, abs=MM_PER_COUNT * 1e-3 / 0.235)
    assert math.hypot(est.x_m, est.y_m) < 1e-12
    assert est.w_radps > 0


def test_constant_arc_matches_closed_form():
    # wheels 0.3 / 0.2 m/s for 2 s on a 0.235 m base: exact arc of radius R.
    b, vl, vr, dt, steps = 0.235, 0.2, 0.3, 0.015, 133
    odo = EncoderOdometry(mm_per_count=1e-3)  # 1 um per count: no quantisation here
    odo.update(0, 0, 0.0)
    for k in range(1, steps + 1):
        est = odo.update(_wrap16(round(vl * dt * k * 1e6)), _wrap16(round(vr * dt * k * 1e6)), dt * k)
    T = steps * dt
    w, v = (vr - vl) / b, (vr + vl) / 2
    x, y = v / w * math.sin(w * T), v / w * (1 - math.cos(w * T))
    assert est.theta_rad == pytest.approx(w * T, abs=1e-5)
    assert math.hypot(est.x_m - x, est.y_m - y) < 1e-5  # mid-point rule error ~1e-6 m
    assert est.v_mps == pytest.approx(v, rel=1e-3) and est.w_radps == pytest.approx(w, rel=1e-3)


def test_relatch_ignores_jump():
    odo = EncoderOdometry()
    odo.update(100, 100, 0.0)
    odo.update(110, 110, 0.015)
    x = odo.estimate().x_m
    odo.relatch()
    odo.update(-30000, 5000, 0.03)  # robot rebooted / counts unrelated: no motion added
    assert odo.estimate().x_m == x
    odo.update(-29990, 5010, 0.045)
    assert odo.estimate().x_m == pytest.approx(x + 10 * MM_PER_COUNT * 1e-3)


def test_plausibility_check_after_a_gap_keeps_a_stall_and_relatches_a_reboot():
    odo = EncoderOdometry()
    odo.update(1000, 1000, 0.0)
    # 0.5 s gap at 0.2 m/s: 225 counts, within 0.6 m/s * 0.5 s + 20 = 695 counts: kept
    odo.update(1225, 1225, 0.5, check_plausible=True)
    assert odo.estimate().x_m == pytest.approx(225 * MM_PER_COUNT * 1e-3)
    x = odo.estimate().x_m
    odo.update(3, 0, 1.0, check_plausible=True)  # rebooted: counts back near 0
    assert odo.estimate().x_m == x
    odo.update(13, 10, 1.015)
    assert odo.estimate().x_m == pytest.approx(x + 10 * MM_PER_COUNT * 1e-3)


def test_distance_angle_square():
    odo = DistanceAngleOdometry()
    t = 0.0
    for _ in range(4):
        for _ in range(100):  # 1000 mm in 10 mm steps
            t += 0.015
            odo.update(10, 0, t)
        for _ in range(9):  # 90 deg in 10 deg steps, in place
            t += 0.015
            odo.update(0, 10, t)
    est = odo.estimate()
    assert abs(est.x_m) < 1e-9 and abs(est.y_m) < 1e-9
    assert abs(wrap_angle(est.theta_rad)) < 1e-9
    assert est.distance_m == pytest.approx(4.0)


def test_covariance_grows_and_is_symmetric():
    odo = EncoderOdometry(wheel_variance_m=1e-4)
    odo.update(0, 0, 0.0)
    prev = 0.0
    for k in range(1, 200):
        est = odo.update(_wrap16(20 * k), _wrap16(22 * k), 0.015 * k)
        c = est.pose_covariance
        assert c[1] == c[3] and c[2] == c[6] and c[5] == c[7]
        assert c[0] >= 0 and c[4] >= 0 and c[8] >= prev
        prev = c[8]
    # heading variance of pure wheel noise: sum k (|dr| + |dl|) / b^2
    travel = 199 * (20 + 22) * MM_PER_COUNT * 1e-3
    assert est.pose_covariance[8] == pytest.approx(1e-4 * travel / 0.235 ** 2, rel=1e-9)
    six = est.pose_covariance_6x6()
    assert len(six) == 36 and six[0] == c[0] and six[5] == c[2] and six[35] == c[8]
    assert six[14] == six[21] == six[28] == 1e6
    tw = est.twist_covariance_6x6()
    assert len(tw) == 36 and tw[0] > 0 and tw[35] > 0


@pytest.mark.parametrize("kw", [dict(wheel_base_m=0), dict(wheel_base_m=math.nan),
                                dict(wheel_variance_m=-1), dict(velocity_window_s=0),
                                dict(mm_per_count=0)])
def test_bad_parameters(kw):
    with pytest.raises(HardwareConfigError):
        EncoderOdometry(**kw)


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-0.1) == pytest.approx(-0.1)


def test_truncated_angle_bounds():
    assert truncated_angle_bounds_deg(5) == (5.0, 6.0)
    assert truncated_angle_bounds_deg(-5) == (-6.0, -5.0)
    assert truncated_angle_bounds_deg(0) == (-1.0, 1.0)


def _create1_frames(odo, actual_deg_s, requested_mm_s, seconds, read_every, seed=0,
                    read_last=True):
    """Feed a turn in place at ``actual_deg_s`` while the wheels report the request
    (+requested, -requested) mm/s, the angle read (truncated toward zero, reset) every
    0.75..1.25 ``read_every`` 15 ms frames (as the driver varies its read period).
    Returns the true turn (rad)."""
    import random
    rng = random.Random(seed)
    acc = 0.0
    n = round(seconds / 0.015)
    next_read = read_every
    for k in range(1, n + 1):
        acc += actual_deg_s * 0.015
        angle = None
        if k >= next_read or (k == n and read_last):
            angle, acc = int(acc), 0.0
            next_read = k + round(read_every * rng.uniform(0.75, 1.25))
        odo.update(0, requested_mm_s, -requested_mm_s, angle, k * 0.015)
    return math.radians(actual_deg_s * n * 0.015)


def _wheel_mm_s(rate_deg_s, b=0.258):
    return round(math.radians(rate_deg_s) * b / 2 * 1e3)


@pytest.mark.parametrize("actual, requested", [(20.0, 20.0), (90.0, 90.0), (30.2, 20.0),
                                               (-45.0, -30.0), (93.5, 90.0)])
def test_create1_heading_odometry_keeps_slow_and_fast_turns(actual, requested):
    odo = Create1HeadingOdometry()
    odo.update(0, 0, 0, 0, 0.0)          # reference read
    wheel = _wheel_mm_s(requested)
    true = _create1_frames(odo, actual, wheel, 36.0, read_every=67)
    # every read is bounded by its 1-deg truncation interval and the gain converges:
    # measured 0.2 - 1.1 deg per 360 deg over 36 s (2 - 9 turns; 90 deg/s: 0.24)
    per_turn = abs(wrap_angle(odo.estimate().theta_rad - true)) * 2 * math.pi / abs(true)
    assert per_turn < math.radians(1.5)
    requested_rate = math.degrees(2 * wheel * 1e-3 / 0.258)
    assert odo.gain == pytest.approx(actual / requested_rate, rel=0.005)  # 0.2 % seen


def test_create1_heading_odometry_without_reads_drifts_and_reads_every_frame_lose_slow_turns():
    """What the estimator fixes: angle read every frame (truncated: 0 at 20 deg/s) and the
    requested velocities alone (30 vs 20 deg/s) both lose the heading."""
    every_frame = DistanceAngleOdometry()
    acc = 0.0
    for k in range(1, 1201):
        acc += 20.0 * 0.015
        every_frame.update(0, int(acc), k * 0.015)
        acc = 0.0
    assert every_frame.estimate().theta_rad == 0.0          # 18 s at 20 deg/s: nothing
    odo = Create1HeadingOdometry()
    odo.update(0, 0, 0, 0, 0.0)
    _create1_frames(odo, 30.2, _wheel_mm_s(20.0), 0.9, read_every=10_000, read_last=False)
    assert odo.estimate().theta_rad == pytest.approx(math.radians(20.0 * 0.9), rel=0.02)


def test_create1_heading_odometry_reference_and_passive():
    odo = Create1HeadingOdometry()
    odo.update(0, 0, 0, 57, 0.0)         # the first read only sets the reference
    assert odo.estimate().theta_rad == 0.0 and odo.reads == 0
    odo.update(10, 100, -100, None, 0.015, driving=False)
    odo.update(10, 100, -100, None, 0.030, driving=False)   # Passive: no turn predicted
    assert odo.estimate().theta_rad == 0.0 and odo.estimate().x_m == pytest.approx(0.02)
    odo.relatch()
    odo.update(0, 0, 0, -12, 1.0)
    assert odo.estimate().theta_rad == 0.0
