"""PanServoDriver against ServoSimulator over a real pty (pyserial on the pty slave)."""
import math
import time

import pytest
import serial

from dhc_hardware.errors import (DeviceStateError, DeviceTimeoutError, HardwareConfigError,
                                 ProtocolError, TransportError)
from dhc_hardware.servo import control_table as ct
from dhc_hardware.servo import protocol as p
from dhc_hardware.servo.driver import HealthInfo, PanServoDriver, PingInfo, ServoStatusError
from dhc_hardware.servo.simulator import ServoSimulator
from dhc_hardware.servo.transport import serial_transport

ONE_COUNT = ct.RAD_PER_COUNT  # 1.534e-3 rad = 0.088 deg
SPEED = 4.0  # rad/s, simulator motor speed in the timing tests


@pytest.fixture
def sim(tmp_path):
    with ServoSimulator(link_path=tmp_path / "usb-U2D2", max_speed_rad_s=SPEED, seed=11) as simulator:
        yield simulator


@pytest.fixture
def driver(sim):
    with PanServoDriver(serial_transport(sim.port, timeout=0.005), timeout_s=0.05, retries=3) as drv:
        yield drv


@pytest.fixture
def ready(driver):
    driver.configure()
    return driver


def test_ping_reports_the_xm430_w350(driver):
    assert driver.ping() == PingInfo(model_number=1020, firmware_version=38)


def test_configure_selects_extended_position_and_torque(sim, driver):
    assert driver.configure() == PingInfo(1020, 38)
    assert sim.register("operating_mode") == ct.MODE_EXTENDED_POSITION
    assert sim.register("torque_enable") == 1 and driver.torque_enabled()
    before = sim.counters().packets_received
    sim.set_late_replies(0.0, 0.0)
    driver.configure()  # EEPROM already right: no write, the torque is never switched off
    # ping, read the EEPROM block 10..23, torque on
    assert sim.counters().packets_received - before == 3
    assert driver.eeprom.changes == () and driver.eeprom.operating_mode == ct.MODE_EXTENDED_POSITION
    assert driver.present_position() == pytest.approx(0.0, abs=0.5 * ONE_COUNT)


@pytest.mark.parametrize("goal", [1.0, -2.5, math.pi, -math.pi, 0.123456])
def test_goals_are_reached_within_one_count(sim, ready, goal):
    ready.set_goal(goal)
    reached = ready.wait_until_reached(tolerance_rad=ONE_COUNT, timeout_s=3.0)
    # quantisation: the servo stops on the nearest count, half a count at most from the goal
    assert abs(reached - goal) <= 0.5 * ONE_COUNT + 1e-12
    assert abs(sim.angle() - goal) <= 0.5 * ONE_COUNT + 1e-12
    assert not ready.is_moving()


def test_time_to_reach_follows_the_rate_limit(sim, ready):
    start = time.monotonic()
    ready.set_goal(2.0)
    ready.wait_until_reached(tolerance_rad=ONE_COUNT, timeout_s=3.0, poll_interval_s=0.005)
    elapsed = time.monotonic() - start
    expected = 2.0 / SPEED  # 0.5 s at 4 rad/s
    assert expected - 0.02 <= elapsed <= expected + 0.2


def test_profile_velocity_limits_the_speed(sim, ready):
    ready.set_profile_velocity(1.0)
    actual_speed = ct.velocity_units_to_rad_s(sim.register("profile_velocity"))  # 42 units
    assert actual_speed == pytest.approx(1.0, abs=ct.RAD_S_PER_VELOCITY_UNIT / 2)
    start = time.monotonic()
    ready.set_goal(-0.5)
    time.sleep(0.1)
    assert ready.is_moving()
    assert ready.present_velocity() == pytest.approx(-actual_speed, abs=ct.RAD_S_PER_VELOCITY_UNIT)
    state = ready.motion_state()
    assert state.moving and state.velocity_rad_s == pytest.approx(-actual_speed, abs=0.03)
    assert state.position_rad == pytest.approx(sim.angle(), abs=0.02)  # 1 ms apart at 1 rad/s
    ready.wait_until_reached(timeout_s=3.0, poll_interval_s=0.005)
    elapsed = time.monotonic() - start
    assert 0.5 / actual_speed - 0.02 <= elapsed <= 0.5 / actual_speed + 0.2


@pytest.mark.parametrize("goal", [math.pi + 1e-6, -3.2, 10.0, math.nan, math.inf, -math.inf, "left", None])
def test_invalid_goals_are_rejected_before_sending(sim, ready, goal):
    before = sim.counters().packets_received
    with pytest.raises(HardwareConfigError):
        ready.set_goal(goal)
    assert sim.counters().packets_received == before and ready.goal() is None


def test_narrower_limits_are_enforced(sim):
    drv = PanServoDriver(serial_transport(sim.port, timeout=0.005), min_angle_rad=-1.0, max_angle_rad=1.0)
    with drv:
        drv.configure()
        drv.set_goal(1.0)
        with pytest.raises(HardwareConfigError, match="outside"):
            drv.set_goal(1.01)


def test_corrupted_reply_is_retried_and_counted(sim, ready):
    ready.set_goal(0.25)
    ready.wait_until_reached(timeout_s=2.0)
    sim.corrupt_next_reply()
    assert ready.present_position() == pytest.approx(0.25, abs=0.5 * ONE_COUNT)
    status = ready.status()
    assert (status.crc_errors, status.retries, status.timeouts) == (1, 1, 0)


def test_corruption_on_every_attempt_raises_protocol_error(sim, ready):
    sim.corrupt_next_reply(count=4)  # 1 + retries attempts
    with pytest.raises(ProtocolError, match="4 attempts"):
        ready.present_position()
    assert (ready.status().crc_errors, ready.status().retries) == (4, 3)
    assert ready.present_position() == pytest.approx(0.0, abs=0.5 * ONE_COUNT)  # recovers


def test_garbage_before_the_reply_needs_no_retry(sim, ready):
    sim.inject_garbage(40)
    assert ready.ping().model_number == 1020
    assert ready.status().retries == 0 and ready.status().crc_errors == 0


def test_unresponsive_servo_times_out_after_retries_then_recovers(sim, ready):
    sim.set_unresponsive(True)
    start = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match="4 attempts"):
        ready.present_position()
    elapsed = time.monotonic() - start
    assert 4 * 0.05 <= elapsed <= 4 * 0.05 + 0.2
    assert (ready.status().timeouts, ready.status().retries) == (4, 3)
    sim.set_unresponsive(False)
    assert ready.ping().model_number == 1020
    assert ready.present_position() == pytest.approx(0.0, abs=0.5 * ONE_COUNT)


def test_lost_replies_are_retried(sim):
    with PanServoDriver(serial_transport(sim.port, timeout=0.005), retries=8) as drv:
        sim.set_drop_probability(0.3)  # seeded: the same replies are lost on every run
        values = [drv.present_position() for _ in range(20)]
        sim.set_drop_probability(0.0)
        assert values == [0.0] * 20
        status = drv.status()
        # every lost reply is one timeout (of a read or of a resync); a loaded machine can
        # add timeouts of replies that came late, which the resyncs then discard
        assert status.timeouts >= sim.counters().replies_dropped > 0 and status.retries > 0
        assert status.resyncs >= status.retries


class _DamageFirstWrite:
    """Transport wrapper flipping one bit of the first packet written (a line glitch)."""

    def __init__(self, inner):
        self.inner, self.damaged = inner, False
        self.timeout = inner.timeout

    def write(self, data):
        if not self.damaged:
            self.damaged = True
            data = data[:-1] + bytes([data[-1] ^ 0x01])
        return self.inner.write(data)

    def read(self, n):
        return self.inner.read(n)

    def reset_input_buffer(self):
        self.inner.reset_input_buffer()

    def close(self):
        self.inner.close()


def test_servo_reported_crc_error_is_retried(sim):
    with PanServoDriver(_DamageFirstWrite(serial_transport(sim.port, timeout=0.005))) as drv:
        drv.set_torque(True)
        assert sim.register("torque_enable") == 1
        assert drv.status().device_crc_errors == 1 and drv.status().retries == 1
        assert sim.counters().bad_crc_received == 1


def test_refused_instruction_raises_servo_status_error(sim, ready):
    with pytest.raises(ServoStatusError) as info:
        ready.write_item(ct.OPERATING_MODE, ct.MODE_POSITION)  # EEPROM locked by torque
    assert isinstance(info.value, DeviceStateError)
    assert info.value.info.number == p.ErrorNumber.ACCESS
    assert ready.status().retries == 0 and ready.status().last_error_number == p.ErrorNumber.ACCESS
    with pytest.raises(ServoStatusError):
        ready.write(132, b"\x00\x00\x00\x00")  # read-only
    with pytest.raises(HardwareConfigError):
        ready.write_item(ct.TORQUE_ENABLE, 2)  # checked before sending
    with pytest.raises(HardwareConfigError):
        ready.write(65, "1")


def test_hardware_error_alert_is_recorded_and_reboot_recovers(sim, ready):
    sim.inject_hardware_error(ct.HW_ERROR_OVERLOAD)
    ready.present_position()
    status = ready.status()
    assert status.alert and status.last_hardware_error == ct.HW_ERROR_OVERLOAD
    assert not ready.torque_enabled()
    with pytest.raises(ServoStatusError) as info:
        ready.set_torque(True)
    assert info.value.info.number == p.ErrorNumber.RESULT_FAIL and info.value.info.alert
    ready.reboot()
    assert ready.hardware_error() == 0
    ready.configure()
    ready.set_goal(0.5)
    assert ready.wait_until_reached(timeout_s=2.0) == pytest.approx(0.5, abs=ONE_COUNT)


def test_wait_until_reached_errors(sim, ready):
    with pytest.raises(DeviceStateError):
        ready.wait_until_reached()
    ready.set_profile_velocity(0.5)
    ready.set_goal(2.0)
    with pytest.raises(DeviceTimeoutError, match="not reached"):
        ready.wait_until_reached(timeout_s=0.1)


def test_zero_offset_convention(tmp_path):
    with ServoSimulator(link_path=tmp_path / "dxl", zero_offset_counts=1000, initial_angle_rad=0.3) as s:
        with PanServoDriver(serial_transport(s.port, timeout=0.005), zero_offset_counts=1000) as drv:
            drv.configure()
            assert drv.present_position() == pytest.approx(0.3, abs=0.5 * ONE_COUNT)
            assert drv.read_item(ct.PRESENT_POSITION) == 1000 + round(0.3 / ONE_COUNT)
            drv.set_goal(-0.3)
            assert drv.read_item(ct.GOAL_POSITION) == 1000 - round(0.3 / ONE_COUNT)


@pytest.mark.parametrize("kwargs", [
    {"servo_id": 253}, {"servo_id": 1.0}, {"timeout_s": 0.0}, {"timeout_s": math.nan}, {"retries": -1},
    {"min_angle_rad": 1.0, "max_angle_rad": -1.0}, {"max_angle_rad": math.inf},
    {"max_angle_rad": 1e4}, {"zero_offset_counts": 2048.0},
])
def test_constructor_validation(sim, kwargs):
    with pytest.raises(HardwareConfigError):
        PanServoDriver(serial_transport(sim.port, timeout=0.005), **kwargs)


def test_blocking_transport_is_refused(sim):
    with serial.Serial(sim.port, timeout=None) as ser:
        with pytest.raises(HardwareConfigError, match="timeout"):
            PanServoDriver(ser)


def test_closed_transport_raises_transport_error(sim, driver):
    driver.close()
    with pytest.raises(TransportError):
        driver.ping()


def test_vanished_pty_raises_transport_error_not_termios_error(tmp_path):
    """The fake world stops first at mission end: tcflush on the orphaned pty slave raises
    termios.error (EIO), which is not an OSError; the driver must report a TransportError."""
    sim = ServoSimulator(link_path=tmp_path / "usb-U2D2", max_speed_rad_s=SPEED, seed=11)
    sim.start()
    drv = PanServoDriver(serial_transport(sim.port, timeout=0.005), timeout_s=0.05, retries=1)
    assert drv.ping().model_number == 1020
    sim.stop()
    for _ in range(3):                               # every later call fails the same typed way
        with pytest.raises(TransportError, match="servo transport"):
            drv.present_position()
    drv.close()


def test_serial_transport_errors(tmp_path):
    with pytest.raises(TransportError):
        serial_transport(str(tmp_path / "no-such-port"))
    with pytest.raises(HardwareConfigError):
        serial_transport(str(tmp_path / "x"), baud=12345)
    with pytest.raises(HardwareConfigError):
        serial_transport(str(tmp_path / "x"), timeout=None)


# ---------------------------------------------------------------- faults of issue 11
_KNOWN_4_BYTE = {ct.GOAL_POSITION.address: 2048 + 300, ct.PROFILE_VELOCITY.address: 77,
                 ct.PROFILE_ACCELERATION.address: 33, ct.BY_NAME["velocity_limit"].address: 350}


def _naive_read(ser, address, size, timeout_s=0.05):
    """What the driver did before issue 11: discard the input, send, accept the first
    status of the right size. Returns the value or None (timeout)."""
    ser.reset_input_buffer()
    ser.write(p.build_read(1, address, size))
    parser = p.StatusParser()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        parser.feed(ser.read(64))
        st = parser.next_packet()
        if st is not None and len(st.params) == size:
            return int.from_bytes(st.params, "little", signed=True)
    return None


def _late_reply_reads(sim, read, n):
    sim.set_late_replies(0.05, delay_s=0.08)  # later than the 0.05 s timeout
    wrong = answered = 0
    addresses = list(_KNOWN_4_BYTE)
    for k in range(n):
        address = addresses[k % len(addresses)]
        value = read(address)
        if value is not None:
            answered += 1
            wrong += value != _KNOWN_4_BYTE[address]
    sim.set_late_replies(0.0, 0.0)
    return wrong, answered


def test_late_replies_never_give_a_wrong_value(sim, ready):
    """5 % of the replies arrive after the read timed out. The driver matches every
    reply to its request (size, and a resync read after each timeout): 0 wrong values
    over 600 reads of four 4-byte registers. The same fault gives wrong values to a
    driver that takes the first reply of the right size (the issue saw 77 in 1500)."""
    ready.write_item(ct.GOAL_POSITION, 2048 + 300)
    ready.write_item(ct.PROFILE_VELOCITY, 77)
    ready.write_item(ct.PROFILE_ACCELERATION, 33)

    def read(address):
        return int.from_bytes(ready.read(address, 4), "little", signed=True)

    wrong, answered = _late_reply_reads(sim, read, 600)
    st = ready.status()
    assert wrong == 0 and answered == 600
    assert sim.counters().replies_late > 10 and st.resyncs >= st.timeouts > 10
    with serial.Serial(sim.port, timeout=0.005) as ser:
        wrong, answered = _late_reply_reads(sim, lambda a: _naive_read(ser, a, 4), 300)
    assert wrong > 0


@pytest.mark.parametrize("drive_mode, homing, field", [
    (ct.DRIVE_MODE_REVERSE, 0, "reverse"), (ct.DRIVE_MODE_TIME_BASED, 0, "time-based"),
    (0, 512, "Homing Offset 512")])
def test_eeprom_left_by_the_vendor_tool_is_normalised_or_refused(sim, drive_mode, homing, field):
    sim.set_register("drive_mode", drive_mode | ct.DRIVE_MODE_TORQUE_ON_BY_GOAL)
    sim.set_register("homing_offset", homing)
    with PanServoDriver(serial_transport(sim.port, timeout=0.005), eeprom_policy="refuse") as drv:
        with pytest.raises(HardwareConfigError, match=field):
            drv.configure()
        assert sim.register("torque_enable") == 0 and sim.register("homing_offset") == homing
    with PanServoDriver(serial_transport(sim.port, timeout=0.005)) as drv:  # normalise
        drv.configure()
        assert sim.register("drive_mode") == ct.DRIVE_MODE_TORQUE_ON_BY_GOAL  # other bits kept
        assert sim.register("homing_offset") == 0 and drv.eeprom.changes
        assert (drv.eeprom.drive_mode, drv.eeprom.homing_offset_counts) == \
            (drive_mode | ct.DRIVE_MODE_TORQUE_ON_BY_GOAL, homing)
        drv.set_goal(0.5)
        drv.wait_until_reached(timeout_s=2.0)
        assert sim.angle() == pytest.approx(0.5, abs=ONE_COUNT)  # not mirrored, not shifted


def test_reboot_is_detected_and_the_configuration_reapplied(sim, ready):
    ready.configure(profile_velocity_rad_s=2.0)
    ready.set_goal(1.0)
    ready.wait_until_reached(timeout_s=2.0)
    assert not ready.motion_state().tick_jump
    sim.brown_out(boot_time_s=0.0)
    state = ready.motion_state()
    assert state.tick_jump  # the tick restarted
    assert ready.check_health() == HealthInfo(False, 2, 0)
    ready.set_goal(0.5)  # accepted with the torque off ... and ignored: the fault
    time.sleep(0.1)
    assert sim.angle() == pytest.approx(1.0, abs=ONE_COUNT)
    ready.reapply()
    assert sim.register("torque_enable") == 1
    assert sim.register("profile_velocity") == ct.rad_s_to_velocity_units(2.0)
    ready.wait_until_reached(timeout_s=3.0)
    assert sim.angle() == pytest.approx(0.5, abs=ONE_COUNT)
    assert not ready.motion_state().tick_jump


def test_eeprom_policy_is_validated(sim):
    with pytest.raises(HardwareConfigError, match="eeprom_policy"):
        PanServoDriver(serial_transport(sim.port, timeout=0.005), eeprom_policy="fix")
