"""CreateSimulator over a real pseudo-terminal, spoken to with pyserial."""
import os
import time

import pytest
import serial

from dhc_hardware.create import protocol
from dhc_hardware.create.packets import OIMode
from dhc_hardware.create.simulator import CreateSimulator
from dhc_hardware.create.stream_parser import StreamParser
from dhc_hardware.errors import HardwareConfigError


@pytest.fixture
def sim():
    with CreateSimulator(seed=7) as s:
        yield s


def _open(sim):
    return serial.Serial(sim.link_path, 115200, timeout=0.05)


def _read_for(port, seconds):
    data = bytearray()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        data += port.read(max(1, port.in_waiting))
    return bytes(data)


def _wait(pred, timeout=1.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


def test_stable_symlink_and_sensor_query(sim):
    assert os.path.islink(sim.link_path)
    assert os.readlink(sim.link_path) == sim.pty_path and sim.pty_path.startswith("/dev/pts/")
    with _open(sim) as port:
        port.write(protocol.sensors(35))
        assert port.read(1) == b""  # Off mode answers nothing but Start
        port.write(protocol.start() + protocol.sensors(35))
        assert port.read(1) == bytes([OIMode.PASSIVE])
        port.write(protocol.query_list([29, 13]))
        assert port.read(3) == bytes([9, 96, 0])  # cliff signal 2400, no virtual wall


def test_stream_period_is_15_ms(sim):
    with _open(sim) as port:
        port.write(protocol.start() + protocol.stream([29, 13]))
        _read_for(port, 0.05)
        t0 = time.monotonic()
        frames = StreamParser(expected_ids=[29, 13]).feed(_read_for(port, 0.6))
        elapsed = time.monotonic() - t0  # >= 0.6 s: the last read may wait its timeout
    assert abs(len(frames) - elapsed / 0.015) <= 4  # one frame every 15 ms
    assert frames[0] == {29: 2400, 13: 0}


def test_drive_moves_ground_truth(sim):
    sim.set_pose(1.0, 2.0, 0.0)
    with _open(sim) as port:
        port.write(protocol.start() + protocol.safe()
                   + protocol.drive_direct(right_mm_s=200, left_mm_s=200))
        time.sleep(0.5)
        port.write(protocol.drive_direct(right_mm_s=0, left_mm_s=0))
        assert _wait(lambda: sim.wheel_speeds_mm_s() == (0.0, 0.0))
    x, y, th = sim.pose()
    assert 1.0 + 0.2105 * 0.4 < x < 1.0 + 0.2105 * 0.7 and y == 2.0 and th == 0.0
    assert sim.requested_wheel_speeds_mm_s() == (0, 0)
    assert [c.opcode for c in sim.command_log()][:3] == [128, 131, 145]


def test_unplug_and_replug(sim):
    with _open(sim) as port:
        sim.unplug()
        assert not os.path.lexists(sim.link_path) and sim.pty_path is None
        with pytest.raises(serial.SerialException):
            for _ in range(5):
                port.write(protocol.start())
                port.read(1)
    sim.replug()
    assert sim.pty_path is not None and os.readlink(sim.link_path) == sim.pty_path
    with _open(sim) as port:
        port.write(protocol.start() + protocol.sensors(35))
        assert port.read(1) == bytes([1])
    assert sim.stats().plug_count == 2


def test_cut_link_leaves_the_command_pending_across_a_replug(sim):
    with _open(sim) as port:
        port.write(protocol.start() + protocol.safe()
                   + protocol.drive_direct(right_mm_s=200, left_mm_s=200))
        assert _wait(lambda: sim.wheel_speeds_mm_s() == (210.5, 210.5))
        sim.cut_link(3, opcode=145)
        port.write(protocol.drive_direct(right_mm_s=-500, left_mm_s=300))
        assert _wait(lambda: not sim.is_plugged)
    # the robot drives on with its last complete command; the cut one waits for 2 bytes
    assert sim.pending_command() == protocol.drive_direct(right_mm_s=-500, left_mm_s=300)[:3]
    assert sim.wheel_speeds_mm_s() == (210.5, 210.5)
    sim.replug()
    with _open(sim) as port:  # the next client's Start and Safe are taken as the data bytes
        port.write(protocol.start() + protocol.safe())
        assert _wait(lambda: sim.pending_command() == b"")
        # left = 0x8083 (Start, Safe) = -32637, clamped: the robot now reverses at full speed
        assert sim.mode == OIMode.SAFE and sim.requested_wheel_speeds_mm_s() == (-500, -500)
    assert [c.opcode for c in sim.command_log()][-1] == 145


def test_cut_link_without_opcode_and_automatic_replug(sim):
    with _open(sim) as port:
        sim.cut_link(2, replug_after_s=0.1)
        port.write(protocol.start() + protocol.stream([7, 35]))
        assert _wait(lambda: not sim.is_plugged)
    assert sim.pending_command() == bytes([148])  # Start went through, the Stream was cut
    assert sim.mode == OIMode.PASSIVE and sim.stream_ids() == ()
    assert _wait(lambda: sim.is_plugged, 2.0) and sim.stats().plug_count == 2
    for bad in (dict(keep_bytes=0), dict(keep_bytes=1, opcode=300),
                dict(keep_bytes=1, replug_after_s=-1)):
        with pytest.raises(HardwareConfigError):
            sim.cut_link(**bad)


def _garbage_bytes(seed):
    with CreateSimulator(seed=seed) as s, _open(s) as port:
        s.inject_garbage(64)  # no stream running: sent at once
        return _read_for(port, 0.2)


def test_garbage_is_deterministic_given_seed():
    a, b, c = _garbage_bytes(3), _garbage_bytes(3), _garbage_bytes(4)
    assert len(a) == 64 and a == b and a != c


def test_garbage_inside_stream_frame_corrupts_it(sim):
    with _open(sim) as port:
        port.write(protocol.start() + protocol.stream([29, 13]))
        _read_for(port, 0.05)
        sim.inject_garbage(30)
        parser = StreamParser(expected_ids=[29, 13])
        frames = parser.feed(_read_for(port, 0.3))
    assert sim.stats().garbage_bytes_sent == 30
    assert parser.corrupt_frames >= 1 and len(frames) >= 15
    assert parser.bytes_discarded >= 30  # at least the junk


def test_drop_probability_and_stall(sim):
    with _open(sim) as port:
        port.write(protocol.start() + protocol.stream([29, 13]))
        _read_for(port, 0.05)
        sim.set_drop_probability(1.0)
        _read_for(port, 0.02)  # a frame already on its way
        assert _read_for(port, 0.1) == b""
        sim.set_drop_probability(0.0)
        sim.stall_stream(0.5)  # each _read_for may overrun by one 50 ms read timeout
        _read_for(port, 0.02)
        assert _read_for(port, 0.12) == b""
        assert len(StreamParser(expected_ids=[29, 13]).feed(_read_for(port, 0.6))) >= 8
        sim.stall_stream(True)
        _read_for(port, 0.02)
        assert _read_for(port, 0.1) == b""
        sim.stall_stream(False)
        assert len(_read_for(port, 0.1)) >= 8 * 4
    assert sim.stats().bytes_dropped > 0


def test_wheel_drop_in_safe_mode_stops_robot(sim):
    with _open(sim) as port:
        port.write(protocol.start() + protocol.safe()
                   + protocol.drive_direct(right_mm_s=300, left_mm_s=300))
        assert _wait(lambda: sim.wheel_speeds_mm_s()[0] > 0)
        sim.set_wheel_drop(True, "left")
        assert _wait(lambda: sim.mode == OIMode.PASSIVE)
        assert sim.wheel_speeds_mm_s() == (0.0, 0.0) and sim.passive_reason == "wheel drop"
        port.write(protocol.sensors(7))
        assert port.read(1) == bytes([0b1000])
        sim.set_bump(True, False)
        port.write(protocol.sensors(7))
        assert port.read(1) == bytes([0b1010])


def test_bad_arguments(tmp_path):
    f = tmp_path / "notalink"
    f.write_text("x")
    with pytest.raises(HardwareConfigError):
        CreateSimulator(link_path=f)
    with pytest.raises(HardwareConfigError):
        CreateSimulator(physics_rate_hz=50)
    with CreateSimulator(link_path=tmp_path / "create0") as s:
        assert os.path.islink(tmp_path / "create0")
        for call in (lambda: s.set_drop_probability(1.5), lambda: s.stall_stream(-1),
                     lambda: s.inject_garbage(0), lambda: s.set_wheel_drop(True, "caster"),
                     lambda: s.set_cliff(True, "rear"), lambda: s.set_pose(0, float("nan"), 0)):
            with pytest.raises(HardwareConfigError):
                call()
    assert not os.path.lexists(tmp_path / "create0")


def test_stop_removes_own_tempdir():
    s = CreateSimulator().start()
    link = s.link_path
    s.stop()
    assert not os.path.exists(os.path.dirname(link))
