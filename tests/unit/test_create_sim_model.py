"""Simulated Create device model (clock-free): OI modes, kinematics, sensors, safety."""
import math

import pytest

from dhc_hardware.create import protocol
from dhc_hardware.create.odometry import MM_PER_COUNT
from dhc_hardware.create.packets import CREATE1, CREATE2, OIMode
from dhc_hardware.create.protocol import CommandDecoder
from dhc_hardware.create.sim_model import BOOT_BANNER, CreateModel, quantize_wheel_speed
from dhc_hardware.errors import HardwareConfigError


def send(model, *chunks):
    dec = CommandDecoder(model.model)
    return b"".join(model.handle(c) for c in dec.feed(b"".join(chunks)))


def run(model, seconds, dt=0.005):
    for _ in range(round(seconds / dt)):
        model.step(dt)


def test_quantized_speed_levels():
    assert [quantize_wheel_speed(v) for v in (0, 10, -10, 11, 39, 40, 200, -200, 480, 500, 900)] == \
        [0, 0, 0, 39.5, 39.5, 68.0, 210.5, -210.5, 495.5, 500, 500]
    assert quantize_wheel_speed(123, "exact") == 123.0


def test_mode_state_machine():
    m = CreateModel(CREATE2)
    assert m.mode == OIMode.OFF
    send(m, protocol.safe(), protocol.drive_direct(right_mm_s=100, left_mm_s=100))
    assert m.mode == OIMode.OFF and m.right_mm_s == 0  # Off: only Start is heard
    send(m, protocol.start())
    assert m.mode == OIMode.PASSIVE
    send(m, protocol.drive(200, protocol.RADIUS_STRAIGHT))
    assert m.left_mm_s == 0  # Passive: drive ignored
    send(m, protocol.safe(), protocol.drive(200, protocol.RADIUS_STRAIGHT))
    assert m.mode == OIMode.SAFE and m.left_mm_s == m.right_mm_s == 210.5
    send(m, protocol.full())
    assert m.mode == OIMode.FULL
    send(m, protocol.start())
    assert m.mode == OIMode.PASSIVE and m.left_mm_s == 0  # Start stops the wheels
    send(m, protocol.safe(), protocol.stream([7]), protocol.stop())
    assert m.mode == OIMode.OFF and m.stream_ids == () and m.stream_frame() is None


def test_reset_clears_encoders_and_sends_banner():
    m = CreateModel(CREATE2)
    send(m, protocol.start(), protocol.safe(), protocol.drive_direct(right_mm_s=300, left_mm_s=300))
    run(m, 0.5)
    assert m.encoder_counts()[0] > 0
    assert send(m, protocol.reset()) == BOOT_BANNER
    assert m.mode == OIMode.OFF and m.encoder_counts() == (0, 0) and m.left_mm_s == 0


def test_straight_drive_and_encoders():
    m = CreateModel(CREATE2, speed_model="exact")
    send(m, protocol.start(), protocol.safe(), protocol.drive_direct(right_mm_s=200, left_mm_s=200))
    run(m, 1.0)
    assert m.x == pytest.approx(0.2, abs=1e-9) and m.y == pytest.approx(0) and m.theta == 0
    assert m.encoder_counts() == (math.floor(200 / MM_PER_COUNT),) * 2


def test_drive_radius_and_spin():
    m = CreateModel(CREATE2, speed_model="exact")
    send(m, protocol.start(), protocol.safe(), protocol.drive(200, 500))
    # R = 500 mm, half base 117.5 mm: right = 200 * 617.5 / 500, left = 200 * 382.5 / 500
    assert (m.req_right, m.req_left) == (247, 153)
    send(m, protocol.drive(100, protocol.RADIUS_TURN_CW))
    assert (m.req_right, m.req_left) == (-100, 100)
    run(m, 1.0)
    assert m.theta == pytest.approx(-0.2 / 0.235, abs=1e-9)
    assert math.hypot(m.x, m.y) < 1e-9


def test_encoder_rollover_int16():
    m = CreateModel(CREATE2, speed_model="exact")
    send(m, protocol.start(), protocol.full(), protocol.drive_direct(right_mm_s=500, left_mm_s=-500))
    run(m, 30.0, dt=0.05)  # 15 m of wheel travel = 33741 counts > 32767
    left, right = m.encoder_counts()
    assert right == ((math.floor(15000 / MM_PER_COUNT) + 0x8000) & 0xFFFF) - 0x8000 < 0
    assert left == -right - 1 or left == -right  # floor of the negative count


def _read_distance_angle(m, period_s, seconds):
    dist = ang = 0
    for _ in range(round(seconds / period_s)):
        run(m, period_s)
        v = m.sensor_values((19, 20))
        dist, ang = dist + v[19], ang + v[20]
    return dist, ang


def test_distance_angle_keep_remainders():
    m = CreateModel(CREATE1, speed_model="exact", angle_keeps_remainder=True)
    send(m, protocol.start(), protocol.safe(), protocol.drive_direct(right_mm_s=77, left_mm_s=33))
    dist, ang = _read_distance_angle(m, 0.015, 3.0)
    assert dist == pytest.approx(55 * 3.0, abs=1)  # integer reports keep the fractions
    assert ang == pytest.approx(math.degrees(44e-3 * 3.0 / 0.258), abs=1)
    assert CreateModel(CREATE2).angle_keeps_remainder


def test_create1_angle_is_truncated_and_reset_at_every_read():
    """The real Create 1: whole degrees, the fraction lost at each read. 14.7 deg/s read
    every 15 ms is 0.22 deg a read: no turn at all; read once a second, 14 of 14.7."""
    m = CreateModel(CREATE1, speed_model="exact")
    assert not m.angle_keeps_remainder
    send(m, protocol.start(), protocol.safe(), protocol.drive_direct(right_mm_s=77, left_mm_s=11))
    rate = math.degrees(66e-3 / 0.258)
    dist, ang = _read_distance_angle(m, 0.015, 3.0)
    assert ang == 0 and dist == pytest.approx(44 * 3.0, abs=1)  # distance keeps its remainder
    _, ang = _read_distance_angle(m, 1.0, 3.0)
    assert ang == 3 * math.floor(rate) == 42
    send(m, protocol.drive_direct(right_mm_s=11, left_mm_s=77))
    _, ang = _read_distance_angle(m, 1.0, 1.0)
    assert ang == -14  # toward zero for a clockwise turn too


def test_safe_fallbacks():
    m = CreateModel(CREATE2)
    send(m, protocol.start(), protocol.safe(), protocol.drive_direct(right_mm_s=-200, left_mm_s=-200))
    m.cliffs[1] = True
    run(m, 0.1)
    assert m.mode == OIMode.SAFE  # backing away from a cliff is allowed
    send(m, protocol.drive_direct(right_mm_s=100, left_mm_s=100))
    run(m, 0.01)
    assert m.mode == OIMode.PASSIVE and m.passive_reason == "cliff" and m.left_mm_s == 0
    m.cliffs[1] = False
    send(m, protocol.safe())
    m.drop_left = True
    run(m, 0.01)
    assert m.mode == OIMode.PASSIVE and m.passive_reason == "wheel drop"
    send(m, protocol.full(), protocol.drive_direct(right_mm_s=100, left_mm_s=100))
    run(m, 0.1)
    assert m.mode == OIMode.FULL and m.left_mm_s > 0  # Full mode: no protection


def test_sensor_replies_and_stream_frame():
    m = CreateModel(CREATE2)
    send(m, protocol.start())
    assert send(m, protocol.sensors(35)) == bytes([1])
    m.cliffs[1] = True
    reply = send(m, protocol.query_list([29, 13]))
    assert reply == bytes([0, 40, 0])  # cliff signal 40 (cliff seen), virtual wall 0
    assert len(send(m, protocol.sensors(100))) == 80
    assert send(m, bytes([142, 99])) == b""  # unknown packet: no reply
    send(m, protocol.stream([29, 13]))
    frame = m.stream_frame()
    assert frame == bytes([19, 5, 29, 0, 40, 13, 0, (-(19 + 5 + 29 + 40 + 13)) & 0xFF])
    send(m, protocol.pause_resume_stream(False))
    assert m.stream_frame() is None
    send(m, protocol.pause_resume_stream(True))
    assert m.stream_frame() is not None


def test_stream_bandwidth_overflow_truncates():
    m = CreateModel(CREATE2)
    send(m, protocol.start(), bytes([148, 3, 100, 100, 100]))  # 246-byte frame > 172
    assert len(m.stream_frame()) == 172 and m.overflowed_frames == 1
    send(m, protocol.baud(19200))
    assert m.baud == 19200 and len(m.stream_frame()) == 28


def test_battery_drains():
    m = CreateModel(CREATE2, battery_charge_mah=2000)
    send(m, protocol.start(), protocol.safe(), protocol.drive_direct(right_mm_s=500, left_mm_s=500))
    run(m, 36.0, dt=0.05)
    # current = -(150 + 0.6 * 1000) mA for 0.01 h = 7.5 mAh
    assert m.charge_mah == pytest.approx(2000 - 7.5, abs=0.01)
    v = m.sensor_values((22, 23, 25, 26))
    assert v[23] == -750 and v[25] == 1992 and v[26] == 2696 and 13000 < v[22] < 16500


def test_create1_model():
    m = CreateModel(CREATE1)
    send(m, protocol.start(), protocol.safe(), bytes([173]))
    assert m.mode == OIMode.SAFE  # no Stop on a Create 1
    assert send(m, bytes([142, 43])) == b""
    m.drop_caster = True
    assert send(m, protocol.sensors(7)) == bytes([16])


def test_bad_parameters():
    with pytest.raises(HardwareConfigError):
        CreateModel(speed_model="pid")
    with pytest.raises(HardwareConfigError):
        CreateModel(battery_charge_mah=5000)
