"""ServoSimulator over a real pty: control-table rules, instructions, faults, dynamixel-sdk."""
import math
import os
import time

import pytest
import serial
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler
from dynamixel_sdk.protocol2_packet_handler import ERRNUM_ACCESS

from dhc_hardware.errors import HardwareConfigError
from dhc_hardware.servo import control_table as ct
from dhc_hardware.servo import protocol as p
from dhc_hardware.servo.simulator import ServoSimulator


class FakeClock:
    """Manually advanced monotonic clock, s."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.fixture
def sim(tmp_path):
    with ServoSimulator(link_path=tmp_path / "dxl", seed=7) as simulator:
        yield simulator


@pytest.fixture
def line(sim):
    ser = serial.Serial(sim.port, 57600, timeout=0.01)
    yield ser
    ser.close()


def exchange(ser, packet, timeout=0.2):
    """Send one instruction packet, return (StatusPacket or None, raw bytes received)."""
    ser.reset_input_buffer()
    ser.write(packet)
    parser = p.StatusParser()
    raw = bytearray()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        data = ser.read(64)
        raw += data
        parser.feed(data)
        status = parser.next_packet()
        if status is not None:
            return status, bytes(raw)
    return None, bytes(raw)


def write(ser, item, value, dxl_id=1):
    return exchange(ser, p.build_write(dxl_id, item.address, item.encode(value)))[0]


def test_symlink_points_at_the_pty_and_is_removed(tmp_path):
    link = tmp_path / "by-id" / "usb-sim-U2D2"
    link.parent.mkdir()
    simulator = ServoSimulator(link_path=link).start()
    assert os.path.islink(link) and os.readlink(link).startswith("/dev/pts/")
    assert simulator.start() is simulator  # idempotent
    simulator.stop()
    assert not os.path.lexists(link)


def test_refuses_to_clobber_a_regular_file(tmp_path):
    path = tmp_path / "not-a-link"
    path.write_text("keep me")
    with pytest.raises(HardwareConfigError):
        ServoSimulator(link_path=path).start()
    assert path.read_text() == "keep me"


def test_dynamixel_sdk_talks_to_the_simulator(sim):
    port, handler = PortHandler(sim.port), PacketHandler(2.0)
    assert port.openPort() and port.setBaudRate(57600)
    try:
        model, result, error = handler.ping(port, 1)
        assert (model, result, error) == (1020, COMM_SUCCESS, 0)
        position, result, error = handler.read4ByteTxRx(port, 1, 132)
        assert (position, result, error) == (2048, COMM_SUCCESS, 0)
        assert handler.write1ByteTxRx(port, 1, 11, 4) == (COMM_SUCCESS, 0)
        assert handler.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
        # EEPROM is locked while the torque is on
        assert handler.write1ByteTxRx(port, 1, 11, 3) == (COMM_SUCCESS, ERRNUM_ACCESS)
        assert handler.write4ByteTxRx(port, 1, 116, 2048 + 512) == (COMM_SUCCESS, 0)
        deadline = time.monotonic() + 2.0
        while handler.read4ByteTxRx(port, 1, 132)[0] != 2560 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert handler.read4ByteTxRx(port, 1, 132) == (2560, COMM_SUCCESS, 0)
        assert sim.angle() == pytest.approx(512 * ct.RAD_PER_COUNT, abs=1e-12)
        assert handler.read1ByteTxRx(port, 1, 122) == (0, COMM_SUCCESS, 0)
    finally:
        port.closePort()


def test_eeprom_write_with_torque_on_is_refused_with_access_error(sim, line):
    assert write(line, ct.TORQUE_ENABLE, 1).error == 0
    status = write(line, ct.OPERATING_MODE, ct.MODE_EXTENDED_POSITION)
    assert status.error_number == p.ErrorNumber.ACCESS and not status.alert
    assert sim.register("operating_mode") == ct.MODE_POSITION
    assert write(line, ct.TORQUE_ENABLE, 0).error == 0
    assert write(line, ct.OPERATING_MODE, ct.MODE_EXTENDED_POSITION).error == 0
    assert sim.register("operating_mode") == ct.MODE_EXTENDED_POSITION


@pytest.mark.parametrize("address, data, error", [
    (132, b"\x00\x00\x00\x00", p.ErrorNumber.ACCESS),       # present position is read-only
    (116, b"\x00\x02", p.ErrorNumber.DATA_LENGTH),          # half of goal position
    (11, b"\x02", p.ErrorNumber.DATA_RANGE),                # no operating mode 2
    (64, b"\x02", p.ErrorNumber.DATA_RANGE),                # torque enable is 0 / 1
    (14, b"\x00", p.ErrorNumber.ACCESS),                    # undefined address
    (146, b"\x00\x00", p.ErrorNumber.ACCESS),               # beyond the table
    (116, (3000).to_bytes(4, "little") + b"\x00\x00", p.ErrorNumber.ACCESS),  # into 120 (R)
    (116, (3000).to_bytes(4, "little") + b"\x00", p.ErrorNumber.DATA_LENGTH),  # half of 120
    (116, (5000).to_bytes(4, "little"), p.ErrorNumber.DATA_LIMIT),  # mode 3: above max limit
    (116, (2_000_000).to_bytes(4, "little"), p.ErrorNumber.DATA_RANGE),
])
def test_invalid_writes_are_refused_and_change_nothing(sim, line, address, data, error):
    before = sim.register("goal_position"), sim.register("operating_mode")
    status, _ = exchange(line, p.build_write(1, address, data))
    assert status.error_number == error and status.params == b""
    assert (sim.register("goal_position"), sim.register("operating_mode")) == before


def test_multi_item_write_and_read(sim, line):
    data = ct.PROFILE_ACCELERATION.encode(10) + ct.PROFILE_VELOCITY.encode(100)
    assert exchange(line, p.build_write(1, 108, data))[0].error == 0
    status, _ = exchange(line, p.build_read(1, 108, 8))
    assert status.error == 0 and status.params == data
    status, _ = exchange(line, p.build_read(1, 0, 147))  # whole table
    assert len(status.params) == 147 and status.params[0:2] == (1020).to_bytes(2, "little")
    assert exchange(line, p.build_read(1, 140, 8))[0].error_number == p.ErrorNumber.ACCESS
    assert exchange(line, p.build_read(1, 0, 0))[0].error_number == p.ErrorNumber.DATA_LENGTH


def test_mode_change_resets_the_profile(sim, line):
    write(line, ct.PROFILE_VELOCITY, 100)
    write(line, ct.OPERATING_MODE, ct.MODE_EXTENDED_POSITION)
    assert sim.register("profile_velocity") == 0


def test_undefined_instruction_gets_instruction_error(line):
    status, _ = exchange(line, p.encode_packet(1, p.Instruction.ACTION))
    assert status.error_number == p.ErrorNumber.INSTRUCTION
    status, _ = exchange(line, p.encode_packet(1, 0x7E))
    assert status.error_number == p.ErrorNumber.INSTRUCTION


def test_bad_crc_is_answered_with_crc_error_and_not_executed(sim, line):
    packet = bytearray(p.build_write(1, 64, b"\x01"))
    packet[-1] ^= 0x5A
    status, _ = exchange(line, bytes(packet))
    assert status == p.StatusPacket(1, p.ErrorNumber.CRC, b"")
    assert sim.register("torque_enable") == 0
    assert sim.counters().bad_crc_received == 1


def test_bad_crc_can_be_ignored_silently(tmp_path):
    with ServoSimulator(link_path=tmp_path / "dxl", reply_on_bad_crc=False) as simulator:
        with serial.Serial(simulator.port, timeout=0.01) as ser:
            packet = bytearray(p.build_ping(1))
            packet[-2] ^= 1
            assert exchange(ser, bytes(packet), timeout=0.1) == (None, b"")
            assert exchange(ser, p.build_ping(1))[0].params == bytes([0xFC, 0x03, 38])


def test_other_ids_are_ignored_and_broadcast_handled(sim, line):
    assert exchange(line, p.build_ping(2), timeout=0.1) == (None, b"")
    assert exchange(line, p.build_ping(p.BROADCAST_ID))[0].packet_id == 1
    # broadcast write executes without a reply
    assert exchange(line, p.build_write(p.BROADCAST_ID, 65, b"\x01"), timeout=0.1) == (None, b"")
    assert sim.register("led") == 1


def test_sync_write_and_sync_read(sim, line):
    write(line, ct.TORQUE_ENABLE, 1)
    packet = p.build_sync_write(116, 4, {3: ct.GOAL_POSITION.encode(0), 1: ct.GOAL_POSITION.encode(2100)})
    assert exchange(line, packet, timeout=0.1) == (None, b"")
    assert sim.register("goal_position") == 2100
    status, _ = exchange(line, p.build_sync_read(116, 4, [1, 3]))
    assert status.packet_id == 1 and ct.GOAL_POSITION.decode(status.params) == 2100


def test_status_return_level_one_answers_reads_only(sim, line):
    write(line, ct.STATUS_RETURN_LEVEL, 1)
    assert write(line, ct.LED, 1) is None
    assert sim.register("led") == 1
    assert exchange(line, p.build_read(1, 65, 1))[0].params == b"\x01"
    assert exchange(line, p.build_ping(1))[0] is not None


def test_reboot_keeps_eeprom_resets_ram_and_reads_one_turn(tmp_path):
    with ServoSimulator(link_path=tmp_path / "dxl", max_speed_rad_s=50.0) as simulator, \
            serial.Serial(simulator.port, timeout=0.01) as ser:
        write(ser, ct.OPERATING_MODE, ct.MODE_EXTENDED_POSITION)
        write(ser, ct.BY_NAME["velocity_limit"], 1023)  # 24.5 rad/s: a quick turn
        write(ser, ct.TORQUE_ENABLE, 1)
        write(ser, ct.GOAL_POSITION, 4096 + 2048 + 100)  # 1 turn and 100 counts further
        deadline = time.monotonic() + 3.0
        while simulator.register("moving") and time.monotonic() < deadline:
            time.sleep(0.02)
        assert simulator.register("present_position") == 4096 + 2148
        assert exchange(ser, p.build_reboot(1))[0] == p.StatusPacket(1, 0, b"")
        assert simulator.register("present_position") == 2148
        assert simulator.register("operating_mode") == ct.MODE_EXTENDED_POSITION
        assert simulator.register("velocity_limit") == 1023
        assert simulator.register("torque_enable") == 0


def test_rate_limited_motion_with_a_fake_clock(tmp_path):
    clock = FakeClock()
    with ServoSimulator(link_path=tmp_path / "dxl", max_speed_rad_s=2.0, clock=clock) as simulator, \
            serial.Serial(simulator.port, timeout=0.01) as ser:
        write(ser, ct.OPERATING_MODE, ct.MODE_EXTENDED_POSITION)
        write(ser, ct.TORQUE_ENABLE, 1)
        write(ser, ct.GOAL_POSITION, ct.radians_to_counts(1.0))
        assert simulator.angle() == 0.0 and simulator.register("moving") == 1
        clock.now += 0.25
        assert simulator.angle() == pytest.approx(0.5, abs=1e-9)
        speed_units = simulator.register("present_velocity")
        assert ct.velocity_units_to_rad_s(speed_units) == pytest.approx(2.0, abs=ct.RAD_S_PER_VELOCITY_UNIT)
        clock.now += 0.3
        target = ct.counts_to_radians(ct.radians_to_counts(1.0))
        assert simulator.angle() == pytest.approx(target, abs=1e-12)
        assert simulator.register("moving") == 0 and simulator.register("present_velocity") == 0
        # Profile Velocity below the motor speed limits the speed: 40 units = 0.959 rad/s
        write(ser, ct.PROFILE_VELOCITY, 40)
        write(ser, ct.GOAL_POSITION, ct.radians_to_counts(0.0))
        clock.now += 0.5
        expected = target - 0.5 * ct.velocity_units_to_rad_s(40)
        assert simulator.angle() == pytest.approx(expected, abs=1e-9)
        # torque off: the horn stays where it is
        write(ser, ct.TORQUE_ENABLE, 0)
        clock.now += 5.0
        assert simulator.angle() == pytest.approx(expected, abs=1e-9)


def test_fault_garbage_then_valid_reply(sim, line):
    sim.inject_garbage(25)
    status, raw = exchange(line, p.build_ping(1))
    assert status.params == bytes([0xFC, 0x03, 38]) and len(raw) == 25 + 14


def test_fault_corrupt_next_reply(sim, line):
    sim.corrupt_next_reply()
    line.write(p.build_ping(1))
    time.sleep(0.05)
    raw = line.read(64)
    with pytest.raises(p.CrcMismatchError):
        p.parse_status_packet(raw)
    assert exchange(line, p.build_ping(1))[0] is not None  # only one reply corrupted
    assert sim.counters().replies_corrupted == 1


def test_fault_unresponsive(sim, line):
    sim.set_unresponsive(True)
    assert exchange(line, p.build_ping(1), timeout=0.1) == (None, b"")
    sim.set_unresponsive(False)
    assert exchange(line, p.build_ping(1))[0] is not None


def _drop_pattern(tmp_path, seed):
    with ServoSimulator(link_path=tmp_path / f"dxl{seed}", seed=seed) as simulator, \
            serial.Serial(simulator.port, timeout=0.01) as ser:
        simulator.set_drop_probability(0.5)
        return [exchange(ser, p.build_ping(1), timeout=0.05)[0] is None for _ in range(16)]


def test_fault_drop_probability_is_seeded(tmp_path):
    first, again = _drop_pattern(tmp_path, 3), _drop_pattern(tmp_path, 3)
    assert first == again and 2 <= sum(first) <= 14
    with pytest.raises(HardwareConfigError):
        ServoSimulator().set_drop_probability(1.5)


def test_hardware_error_sets_alert_and_needs_a_reboot(sim, line):
    write(line, ct.TORQUE_ENABLE, 1)
    sim.inject_hardware_error(ct.HW_ERROR_OVERLOAD)
    status, _ = exchange(line, p.build_read(1, 70, 1))
    assert status.alert and status.error_number == 0 and status.params == b"\x20"
    assert sim.register("torque_enable") == 0
    assert write(line, ct.TORQUE_ENABLE, 1).error == p.ALERT_BIT | p.ErrorNumber.RESULT_FAIL
    exchange(line, p.build_reboot(1))
    assert write(line, ct.TORQUE_ENABLE, 1).error == 0


def test_constructor_validation():
    for kwargs in ({"servo_id": 253}, {"max_speed_rad_s": 0.0}, {"max_speed_rad_s": math.nan},
                   {"initial_angle_rad": math.inf}):
        with pytest.raises(HardwareConfigError):
            ServoSimulator(**kwargs)


# ---------------------------------------------------------------- faults of issue 11
def _configured(ser, goal=None):
    write(ser, ct.OPERATING_MODE, ct.MODE_EXTENDED_POSITION)
    write(ser, ct.TORQUE_ENABLE, 1)
    if goal is not None:
        write(ser, ct.GOAL_POSITION, goal)


def test_brown_out_resets_ram_restarts_the_tick_and_is_silent_while_booting(tmp_path):
    clock = FakeClock()
    with ServoSimulator(link_path=tmp_path / "dxl", clock=clock) as simulator, \
            serial.Serial(simulator.port, timeout=0.01) as ser:
        _configured(ser)
        write(ser, ct.PROFILE_VELOCITY, 100)
        clock.now += 20.0
        assert simulator.register("realtime_tick") == 20000
        simulator.brown_out(boot_time_s=0.5)
        assert exchange(ser, p.build_ping(1), timeout=0.05)[0] is None  # booting
        clock.now += 0.6
        assert exchange(ser, p.build_ping(1))[0].params[:2] == bytes([0xFC, 0x03])
        assert simulator.register("torque_enable") == 0 and simulator.register("profile_velocity") == 0
        assert simulator.register("operating_mode") == ct.MODE_EXTENDED_POSITION  # EEPROM kept
        assert simulator.register("realtime_tick") in (599, 600)
        assert simulator.counters().power_ups == 1
        # goals are accepted with the torque off, and ignored: the fault of issue 11
        assert write(ser, ct.GOAL_POSITION, 3000).error == 0
        clock.now += 1.0
        assert simulator.register("present_position") == 2048


def _wait_packets(simulator, n, timeout_s=2.0):
    end = time.monotonic() + timeout_s
    while simulator.counters().packets_received < n and time.monotonic() < end:
        time.sleep(0.002)
    assert simulator.counters().packets_received >= n


def test_late_replies_keep_the_line_order(tmp_path):
    """A delayed reply holds back the ones after it (one line, one FIFO): the client sees
    the late answers first, as the driver's resync assumes."""
    clock = FakeClock()
    with ServoSimulator(link_path=tmp_path / "dxl", clock=clock) as sim, \
            serial.Serial(sim.port, 57600, timeout=0.01) as line:
        sim.set_late_replies(1.0, delay_s=0.1)
        line.write(p.build_read(1, ct.MOVING.address, 1) + p.build_read(1, 0, 2))
        _wait_packets(sim, 2)
        sim.set_late_replies(0.0, 0.0)
        line.write(p.build_read(1, 7, 1))  # answered at once, but queued behind the late two
        _wait_packets(sim, 3)
        assert line.read(64) == b""        # nothing before the late replies are due
        clock.now += 0.1
        parser, statuses = p.StatusParser(), []
        end = time.monotonic() + 2.0
        while len(statuses) < 3 and time.monotonic() < end:
            parser.feed(line.read(64))
            while (st := parser.next_packet()) is not None:
                statuses.append(st)
        assert [len(st.params) for st in statuses] == [1, 2, 1]
        assert statuses[1].params == bytes([0xFC, 0x03]) and statuses[2].params == bytes([1])
        assert sim.counters().replies_late == 2
        with pytest.raises(HardwareConfigError):
            sim.set_late_replies(2.0, 0.1)


def test_unplug_keeps_the_servo_state_and_replug_makes_a_new_pty(tmp_path):
    link = tmp_path / "dxl"
    with ServoSimulator(link_path=link) as simulator:
        first = os.readlink(link)
        with serial.Serial(simulator.port, timeout=0.01) as ser:
            _configured(ser, goal=2548)
            simulator.unplug()
            assert not os.path.lexists(link) and not simulator.is_plugged
            with pytest.raises(serial.SerialException):
                for _ in range(5):
                    ser.write(p.build_ping(1))
                    ser.read(16)
        simulator.replug()
        assert os.readlink(link) != first or simulator.counters().plug_count == 2
        with serial.Serial(simulator.port, timeout=0.01) as ser:
            assert exchange(ser, p.build_read(1, ct.TORQUE_ENABLE.address, 1))[0].params == b"\x01"
        assert simulator.register("goal_position") == 2548 and simulator.counters().plug_count == 2


def test_reverse_drive_mode_mirrors_the_pan_and_time_based_profile_is_a_duration(tmp_path):
    with ServoSimulator(link_path=tmp_path / "dxl", max_speed_rad_s=50.0) as simulator, \
            serial.Serial(simulator.port, timeout=0.01) as ser:
        simulator.set_register("drive_mode", ct.DRIVE_MODE_REVERSE)  # as the vendor tool left it
        _configured(ser)
        start = simulator.register("present_position")
        assert start == -2048  # the centre mark reads mirrored
        write(ser, ct.GOAL_POSITION, start + 500)
        deadline = time.monotonic() + 2.0
        while simulator.register("moving") and time.monotonic() < deadline:
            time.sleep(0.01)
        assert simulator.register("present_position") == start + 500
        assert simulator.angle() == pytest.approx(-500 * ct.RAD_PER_COUNT)  # turned the other way
    clock = FakeClock()
    with ServoSimulator(link_path=tmp_path / "dxl2", clock=clock) as simulator, \
            serial.Serial(simulator.port, timeout=0.01) as ser:
        simulator.set_register("drive_mode", ct.DRIVE_MODE_TIME_BASED)
        _configured(ser)
        write(ser, ct.PROFILE_VELOCITY, 400)   # meant as 400 x 0.229 rpm: here 400 ms
        write(ser, ct.GOAL_POSITION, 2048 + 1000)
        clock.now += 0.2
        assert simulator.register("present_position") == 2048 + 500  # half way in half the time
        clock.now += 0.2
        assert simulator.register("present_position") == 2048 + 1000
        assert simulator.register("moving") == 0
    with pytest.raises(HardwareConfigError):
        ServoSimulator().set_register("drive_mode", 99)


def test_ftdi_latency_timer_emulation(tmp_path):
    from dhc_hardware.ftdi import latency_timer_path
    with ServoSimulator(link_path=tmp_path / "dxl", ftdi_sysfs_root=tmp_path / "sys") as simulator, \
            serial.Serial(simulator.port, timeout=0.005) as ser:
        path = latency_timer_path(simulator.port, tmp_path / "sys")
        assert open(path).read().strip() == "16"
        exchange(ser, p.build_ping(1))
        assert simulator.counters().latency_ms == 16
        with open(path, "w") as fh:
            fh.write("1\n")
        exchange(ser, p.build_ping(1))
        assert simulator.counters().latency_ms == 1
