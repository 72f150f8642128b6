"""CreateDriver against CreateSimulator over a real pty through the real pyserial path."""
import math
import time

import pytest

from dhc_hardware.create import protocol
from dhc_hardware.create.driver import DEFAULT_STREAM_IDS, CreateDriver, stop_sequence
from dhc_hardware.create.odometry import wrap_angle
from dhc_hardware.create.packets import CREATE1, CREATE2, OIMode
from dhc_hardware.create.protocol import CommandDecoder
from dhc_hardware.create.sim_model import CreateModel
from dhc_hardware.create.simulator import CreateSimulator
from dhc_hardware.create.transport import serial_transport_factory
from dhc_hardware.errors import DeviceStateError, HardwareConfigError, TransportError


def wait_for(pred, timeout=2.0, step=0.005):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def drive_for(drv, v, w, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        drv.set_velocity(v, w)
        time.sleep(0.02)


def make(model="create2", seed=1, **kw):
    sim = CreateSimulator(model, seed=seed).start()
    baud = 115200 if model == "create2" else 57600
    kw.setdefault("reconnect_period_s", 0.2)
    drv = CreateDriver(serial_transport_factory(sim.link_path, baud, 0.02), model, **kw).start()
    assert drv.wait_connected(3.0), drv.status()
    return sim, drv


@pytest.fixture
def rig():
    sim, drv = make()
    yield sim, drv
    drv.close()
    sim.stop()


def pose_error(drv, sim):
    o = drv.odometry()
    x, y, th = sim.pose()
    return math.hypot(o.x_m - x, o.y_m - y), abs(wrap_angle(o.theta_rad - th))


def test_connects_in_safe_mode_never_full(rig):
    sim, drv = rig
    st = drv.status()
    assert st.connected and st.state == "ok" and st.oi_mode == OIMode.SAFE
    log = sim.command_log()
    ops = [c.opcode for c in log]
    # Start, Safe, Drive Direct (0, 0), Drive (0 mm/s, nonce radius), Stream; never Full
    assert ops[:5] == [128, 131, 145, 137, 148] and 132 not in ops
    assert log[2].data == bytes(4) and log[3].data[:2] == bytes(2)
    assert st.stop_confirmed and st.stop_sequences == 1 and 0 < st.last_stop_confirm_s < 1.0
    assert sim.stats().unknown_bytes_received == 256  # the flush: zeros are no opcode
    assert sim.stream_ids() == drv.config.stream_packet_ids
    assert st.battery.capacity_ah == pytest.approx(2.696) and 0.9 < st.battery.percentage < 0.95
    assert st.bumps == (False, False) and st.cliffs == (False,) * 4


def _leg(drv, length, speed=0.5, gain=4.0):
    o0 = drv.odometry()
    heading = o0.theta_rad
    while True:
        o = drv.odometry()
        remaining = length - math.hypot(o.x_m - o0.x_m, o.y_m - o0.y_m)
        if remaining <= 0.002:
            break
        drv.set_velocity(min(speed, max(0.05, gain * remaining)),
                         2.0 * wrap_angle(heading - o.theta_rad))
        time.sleep(0.01)
    drv.set_velocity(0.0, 0.0)


def _turn(drv, angle):
    target = wrap_angle(drv.odometry().theta_rad + angle)
    while True:
        err = wrap_angle(target - drv.odometry().theta_rad)
        if abs(err) < 0.004:
            break
        drv.set_velocity(0.0, math.copysign(min(1.5, max(0.3, 3.0 * abs(err))), err))
        time.sleep(0.01)
    drv.set_velocity(0.0, 0.0)


def test_one_metre_square_odometry_closes(rig):
    sim, drv = rig
    worst = 0.0
    for _ in range(4):
        _leg(drv, 1.0)
        worst = max(worst, pose_error(drv, sim)[0])
        _turn(drv, math.pi / 2)
    time.sleep(0.1)
    pos_err, th_err = pose_error(drv, sim)
    x, y, th = sim.pose()
    # Measured here (3 runs): odometry vs ground truth <= 0.3 mm / 0.06 deg at the end,
    # <= 0.6 mm anywhere; the driven square itself closes to <= 3.4 mm / 0.23 deg
    # (stopping precision with 28.5 mm/s speed steps and 15 ms frames). Bounds below
    # leave room for a loaded machine.
    assert pos_err < 0.005 and th_err < math.radians(0.5) and worst < 0.005
    assert math.hypot(x, y) < 0.03 and abs(wrap_angle(th)) < math.radians(2.0)
    assert drv.odometry().distance_m == pytest.approx(4.0, abs=0.05)


def test_wheel_drop_stops_and_reports_passive(rig):
    sim, drv = rig
    drive_for(drv, 0.2, 0.0, 0.3)
    assert sim.wheel_speeds_mm_s()[0] > 0
    sim.set_wheel_drop(True)
    assert wait_for(lambda: drv.status().state == "passive", 1.0)
    st = drv.status()
    assert st.passive_reason == "wheel drop" and st.oi_mode == OIMode.PASSIVE
    assert st.wheel_drops == (True, True)
    assert sim.wheel_speeds_mm_s() == (0.0, 0.0)
    res = drv.set_velocity(0.2, 0.0)
    assert not res.sent and res.reason == "passive: wheel drop"
    with pytest.raises(DeviceStateError, match="wheel drop"):
        drv.resume_safe(timeout_s=0.3)  # still dropped: the robot falls back at once
    sim.set_wheel_drop(False)
    drv.resume_safe(timeout_s=1.0)
    assert drv.status().state == "ok"
    drive_for(drv, 0.2, 0.0, 0.2)
    assert sim.wheel_speeds_mm_s()[0] > 0
    assert 132 not in [c.opcode for c in sim.command_log()]


def test_cliff_while_driving_reports_passive(rig):
    sim, drv = rig
    drive_for(drv, 0.2, 0.0, 0.2)
    sim.set_cliff(True, "front_left")
    assert wait_for(lambda: drv.status().state == "passive", 1.0)
    assert drv.status().passive_reason == "cliff" and sim.wheel_speeds_mm_s() == (0.0, 0.0)
    assert drv.status().cliffs == (False, True, False, False)


def test_unplug_replug_recovers_and_odometry_continues(rig):
    sim, drv = rig
    drive_for(drv, 0.2, 0.3, 0.5)
    sim.unplug()
    assert wait_for(lambda: not drv.status().connected, 1.0)
    assert drv.set_velocity(0.2, 0.3).reason == "not connected"
    time.sleep(0.4)  # the robot keeps its last command while the cable is out
    sim.replug()
    assert wait_for(lambda: drv.status().state == "ok", 3.0), drv.status()
    assert drv.status().reconnect_count == 1
    drive_for(drv, 0.2, -0.3, 0.5)
    drv.set_velocity(0.0, 0.0)
    time.sleep(0.1)
    pos_err, th_err = pose_error(drv, sim)
    assert pos_err < 0.005 and th_err < 0.01  # gap motion recovered from the encoders
    assert math.hypot(*sim.pose()[:2]) > 0.2


def test_deadman_stops_wheels(rig):
    sim, drv = rig
    drv.set_velocity(0.2, 0.0)
    t0 = time.monotonic()
    assert wait_for(lambda: sim.requested_wheel_speeds_mm_s() == (200, 200), 0.5)
    assert wait_for(lambda: sim.requested_wheel_speeds_mm_s() == (0, 0), 1.0, step=0.001)
    elapsed = time.monotonic() - t0
    # never before the 0.2 s deadman; after it, one 20 ms read timeout + one 15 ms frame +
    # scheduling: 0.204-0.210 s measured on an idle machine, up to ~0.3 s seen while the
    # rest of the suite loads both cores, so the bound only rules out "did not stop"
    assert 0.19 <= elapsed <= 0.5, elapsed
    assert drv.status().deadman_stops == 1 and drv.status().wheel_command_mm_s == (0, 0)


def test_garbage_bursts_survived(rig):
    sim, drv = rig
    before = drv.status().corrupt_frames
    end = time.monotonic() + 0.8
    k = 0
    while time.monotonic() < end:
        if k % 5 == 0:
            sim.inject_garbage(40)
        drv.set_velocity(0.2, 0.5)
        k += 1
        time.sleep(0.02)
    drv.set_velocity(0.0, 0.0)
    time.sleep(0.1)
    st = drv.status()
    assert st.corrupt_frames > before and st.state == "ok" and st.bytes_discarded >= 40
    assert pose_error(drv, sim)[0] < 0.005  # cumulative encoders: lost frames cost nothing


def test_out_of_range_velocity_is_clamped(rig):
    sim, drv = rig
    res = drv.set_velocity(2.0, 0.0)
    assert res.sent and res.clamped and (res.left_mm_s, res.right_mm_s) == (500, 500)
    assert wait_for(lambda: sim.requested_wheel_speeds_mm_s() == (500, 500), 0.5)
    res = drv.set_velocity(0.4, 4.0)  # wheels 400 -/+ 470 mm/s: scaled to keep the curvature
    assert res.clamped and res.right_mm_s == 500 and res.left_mm_s == round(-70 * 500 / 870)
    res = drv.set_velocity(0.1, 0.5)
    assert not res.clamped and (res.left_mm_s, res.right_mm_s) == (41, 159)
    nan = drv.set_velocity(math.nan, 0.0)
    assert nan.reason == "non-finite command rejected" and (nan.left_mm_s, nan.right_mm_s) == (0, 0)
    assert drv.set_velocity("fast", 0).reason == "non-finite command rejected"
    st = drv.status()
    assert st.commands_clamped == 2 and st.commands_rejected == 2
    assert wait_for(lambda: sim.requested_wheel_speeds_mm_s() == (0, 0), 0.5)


def test_stalled_stream_reports_no_feedback(rig):
    sim, drv = rig
    sim.stall_stream(True)
    assert wait_for(lambda: drv.status().state == "no feedback", 1.0)
    assert drv.set_velocity(0.1, 0.0).reason == "no feedback"
    assert drv.status().last_frame_age_s > 0.25
    assert wait_for(lambda: drv.status().stream_restarts >= 1, 1.0)
    sim.stall_stream(False)
    assert wait_for(lambda: drv.status().state == "ok", 1.5)
    assert drv.set_velocity(0.1, 0.0).sent


def test_close_sends_zero_then_stop():
    sim, drv = make()
    try:
        drive_for(drv, 0.1, 0.0, 0.1)
        drv.close()
        assert drv.status().state == "closed"
        assert wait_for(lambda: sim.mode == OIMode.OFF, 1.0)
        last = sim.command_log()[-2:]
        assert [(c.opcode, c.data) for c in last] == [(145, bytes(4)), (173, b"")]
        assert sim.wheel_speeds_mm_s() == (0.0, 0.0) and sim.stream_ids() == ()
    finally:
        sim.stop()


def test_create1_distance_angle_odometry():
    sim, drv = make(CREATE1)
    try:
        assert drv.status().wheel_drops == (False, False, False)
        _leg(drv, 0.5)
        _turn(drv, math.pi / 2)
        time.sleep(1.3)  # an angle read (every 0.75-1.25 s) bounds the heading after the turn
        _leg(drv, 0.5)
        time.sleep(0.1)
        pos_err, th_err = pose_error(drv, sim)
        # the angle packet is whole degrees, truncated and reset at every read: each read
        # bounds the heading to its 1-degree interval, to its middle when the prediction
        # from the requested velocities misses it (the turn is too unsteady to learn the
        # gain): measured 0.13-0.37 deg and 1-2.5 mm in 3 runs
        assert pos_err < 0.015 and th_err < math.radians(1.0)
        drv.close()
        assert wait_for(lambda: sim.mode == OIMode.PASSIVE and sim.stream_ids() != (), 1.0)
        assert [(c.opcode, c.data) for c in sim.command_log()[-3:]] == [
            (145, bytes(4)), (150, b"\x00"), (128, b"")]
    finally:
        drv.close()
        sim.stop()


def test_sensor_callback_and_errors_in_it():
    seen = []

    def cb(state):
        seen.append(state)
        if len(seen) == 2:
            raise RuntimeError("user bug")

    sim, drv = make(on_sensor_state=cb)
    try:
        assert wait_for(lambda: len(seen) >= 10, 1.0)
        assert seen[-1].oi_mode == OIMode.SAFE and drv.status().state == "ok"
    finally:
        drv.close()
        sim.stop()


def test_no_port_reports_disconnected(tmp_path):
    drv = CreateDriver(serial_transport_factory(str(tmp_path / "nothing")),
                       reconnect_period_s=0.05).start()
    try:
        assert not drv.wait_connected(0.2)
        st = drv.status()
        assert st.state == "disconnected" and "cannot open" in st.last_error
        assert drv.set_velocity(0.1, 0).reason == "not connected"
    finally:
        drv.close()
    with pytest.raises(TransportError):
        serial_transport_factory(str(tmp_path / "nothing"))()


@pytest.mark.parametrize("kw, field", [
    (dict(deadman_timeout_s=0), "deadman_timeout_s"),
    (dict(max_speed_mps=math.inf), "max_speed_mps"),
    (dict(max_wheel_speed_mm_s=600), "max_wheel_speed_mm_s"),
    (dict(stream_packet_ids=[7, 35]), "stream_packet_ids"),
    (dict(stream_packet_ids=[100, 100, 100]), "stream_packet_ids"),
    (dict(model="create3"), "model"),
    (dict(on_sensor_state=5), "on_sensor_state"),
])
def test_bad_configuration(kw, field):
    with pytest.raises(HardwareConfigError, match=field):
        CreateDriver(lambda: None, **kw)
    with pytest.raises(HardwareConfigError, match="baud"):
        serial_transport_factory("/dev/ttyUSB0", baud=1000)


def test_dropped_bytes_survived(rig):
    sim, drv = rig
    sim.set_drop_probability(0.01)
    drive_for(drv, 0.2, 0.4, 0.6)
    sim.set_drop_probability(0.0)
    drv.set_velocity(0.0, 0.0)
    time.sleep(0.1)
    st = drv.status()
    assert st.state == "ok" and st.corrupt_frames >= 1 and sim.stats().bytes_dropped > 0
    assert pose_error(drv, sim)[0] < 0.005


class _BrokenTransport:
    """A transport whose read returns a wrong type: a driver-internal failure."""

    in_waiting = 0
    timeout = None

    def __init__(self):
        self.closed = False

    def read(self, n):
        return "not bytes"

    def write(self, data):
        return len(data)

    def reset_input_buffer(self):
        pass

    def close(self):
        self.closed = True


def test_internal_failure_does_not_kill_the_driver_thread():
    made = []

    def factory():
        made.append(_BrokenTransport())
        return made[-1]

    drv = CreateDriver(factory, reconnect_period_s=0.05, connect_timeout_s=0.1).start()
    try:
        assert wait_for(lambda: len(made) >= 3, 2.0)  # it keeps retrying
        assert all(t.closed for t in made[:-1])
        assert "internal error" in (drv.status().last_error or "")
        assert drv._thread.is_alive()
    finally:
        drv.close()


def test_two_robots_in_one_process():
    (sim_a, drv_a), (sim_b, drv_b) = make(seed=1), make(seed=2)
    try:
        sim_b.set_pose(5.0, 5.0, math.pi)
        end = time.monotonic() + 0.6
        while time.monotonic() < end:
            drv_a.set_velocity(0.2, 0.0)
            drv_b.set_velocity(0.0, 1.0)
            time.sleep(0.02)
        drv_a.set_velocity(0, 0)
        drv_b.set_velocity(0, 0)
        time.sleep(0.1)
        xa, ya, _ = sim_a.pose()
        xb, yb, thb = sim_b.pose()
        assert xa > 0.1 and ya == 0.0 and (xb, yb) == pytest.approx((5.0, 5.0), abs=1e-9)
        assert wrap_angle(thb - math.pi) > 0.4
        assert drv_a.odometry().x_m == pytest.approx(xa, abs=0.002)
        assert drv_b.odometry().theta_rad == pytest.approx(wrap_angle(thb - math.pi), abs=0.01)
    finally:
        for d, s in ((drv_a, sim_a), (drv_b, sim_b)):
            d.close()
            s.stop()


# ---------------------------------------------------------------- half-sent commands
def _example_commands(model):
    """One full example of every multi-byte OI command the decoder knows, data bytes
    chosen to drive fast (500 = 01 F4, -500 = FE 0C) and counts at their maximum.

    Excluded: Baud (129, a zero data byte selects 300 baud: no byte value can complete
    it safely; the driver never sends it)."""
    fixed, variable = protocol._FIXED[model], protocol._VARIABLE[model]
    out = {}
    for op, n in fixed.items():
        if n and op != protocol.Opcode.BAUD:
            out[op] = bytes((op,)) + (b"\x01\xf4\xfe\x0c" * 8)[:n]
    ids = DEFAULT_STREAM_IDS[model]
    out[148] = protocol.stream(ids, model)                       # the driver's own stream
    out[-148] = bytes((148, 255)) + bytes((7,)) * 255           # longest possible request
    out[149] = bytes((149, 255)) + bytes((7,)) * 255
    out[140] = bytes((140, 0, 16)) + bytes((60, 32)) * 16       # song of 16 notes
    if 152 in variable:
        out[152] = bytes((152, 100)) + (bytes((137, 1, 244, 128, 1)) * 20)
    return out


def _driving_model(model):
    m = CreateModel(model, speed_model="exact")
    dec = CommandDecoder(model)
    for cmd in dec.feed(protocol.start() + protocol.safe()
                        + protocol.drive_direct(right_mm_s=-500, left_mm_s=200)):
        m.handle(cmd)
    assert (m.left_mm_s, m.right_mm_s) == (200, -500)
    return m, dec


def _feed(m, dec, data):
    for cmd in dec.feed(data):
        m.handle(cmd)


@pytest.mark.parametrize("model", [CREATE2, CREATE1])
def test_stop_sequence_stops_the_robot_after_every_cut_of_every_command(model):
    """A command cut after any number of its bytes stays pending in the OI and swallows
    what comes next; the driver's stop sequence must leave the robot stopped in Safe,
    at a command boundary, streaming the driver's packets, the nonce reported."""
    ids = DEFAULT_STREAM_IDS[model]
    stream_cmd = protocol.stream(ids, model)
    nonce = 1234
    sequence = b"".join(stop_sequence(stream_cmd, nonce))
    cases = 0
    for op, full in _example_commands(model).items():
        for keep in range(1, len(full)):
            m, dec = _driving_model(model)
            _feed(m, dec, full[:keep])
            assert dec.pending == full[:keep], (op, keep)
            _feed(m, dec, sequence)
            assert dec.pending == b"", (op, keep)
            assert m.mode == OIMode.SAFE, (op, keep)
            assert (m.req_left, m.req_right, m.left_mm_s, m.right_mm_s) == (0, 0, 0, 0), (op, keep)
            assert m.req_velocity == 0 and m.req_radius == nonce, (op, keep)
            assert m.stream_ids == ids, (op, keep)
            cases += 1
    assert cases > 600  # 617 on the Create 2, more on the Create 1 (Script)


def test_without_the_flush_a_cut_drive_direct_keeps_the_robot_driving():
    """The fault the flush removes: the old sequence (Start, Safe, Stream) after a Drive
    Direct cut after 4 of its 5 bytes leaves the robot driving in Safe mode."""
    m, dec = _driving_model(CREATE2)
    _feed(m, dec, protocol.drive_direct(right_mm_s=-500, left_mm_s=200)[:4])
    _feed(m, dec, protocol.start() + protocol.safe() + protocol.stream(DEFAULT_STREAM_IDS[CREATE2]))
    assert m.mode == OIMode.SAFE and m.left_mm_s != 0  # Start was swallowed as a data byte


def _cut_and_reconnect(sim, drv, opcode, keep, trigger):
    """Cut the link in the middle of the next ``opcode`` command, let ``trigger`` make the
    driver send one, replug, and wait until the driver confirmed a stop."""
    sim.cut_link(keep, opcode=opcode)
    trigger()
    assert wait_for(lambda: not sim.is_plugged, 2.0), (opcode, keep)
    assert sim.pending_command()[:1] == bytes((opcode,)) and len(sim.pending_command()) == keep
    time.sleep(0.1)  # the robot drives on while the cable is out
    sim.replug()
    assert wait_for(lambda: drv.status().state == "ok", 3.0), (opcode, keep, drv.status())


@pytest.mark.parametrize("opcode", [145, 148])
def test_reconnect_after_a_cut_command_ends_stopped(opcode):
    """Over the pty with the real driver: the link dies after every possible number of
    bytes of a Drive Direct (while driving at -500 / 200 mm/s) and of the Stream request
    (in the connect sequence); after the reconnect the robot is stopped, the parser is at
    a command boundary and commands work again."""
    sim, drv = make(reconnect_period_s=0.05)
    try:
        length = 5 if opcode == 145 else len(protocol.stream(drv.config.stream_packet_ids))
        for keep in range(1, length):
            drive_for(drv, -0.15, -2.98, 0.1)   # wheels (L, R) = (200, -500) mm/s
            assert sim.requested_wheel_speeds_mm_s() == (200, -500)
            if opcode == 145:
                _cut_and_reconnect(sim, drv, 145, keep, lambda: drv.set_velocity(-0.15, -2.98))
            else:
                _cut_and_reconnect(sim, drv, 148, keep, lambda: (sim.unplug(), sim.replug()))
            assert sim.pending_command() == b""
            assert sim.requested_wheel_speeds_mm_s() == (0, 0), keep
            assert sim.wheel_speeds_mm_s() == (0.0, 0.0), keep
            assert sim.mode == OIMode.SAFE and sim.stream_ids() == drv.config.stream_packet_ids
            st = drv.status()
            assert st.stop_confirmed and st.wheel_command_mm_s == (0, 0)
        assert drv.set_velocity(0.1, 0.0).sent
    finally:
        drv.close()
        sim.stop()


def test_commands_are_refused_until_the_stop_is_confirmed(rig):
    sim, drv = rig
    sim.stall_stream(True)      # no frame can confirm the next stop sequence
    with drv._lock:
        drv._stop_confirmed = False
    assert drv.set_velocity(0.1, 0.0).reason == "stop not confirmed"
    assert drv.status().state == "confirming stop"
    sim.stall_stream(False)     # the supervisor re-sends the stop and the stream confirms it
    assert wait_for(lambda: drv.status().stop_confirmed, 2.0)
    assert drv.set_velocity(0.1, 0.0).sent


def test_mode_change_makes_the_wheel_state_unknown(rig):
    """Someone puts the robot in Full: the driver stops trusting it, sends its stop
    sequence (Safe again) and confirms the stop before it accepts commands."""
    sim, drv = rig
    before = drv.status().stop_sequences
    drive_for(drv, 0.2, 0.0, 0.1)
    with sim._lock:             # another program on the bus: Full mode, driving
        sim._model.mode = OIMode.FULL
    assert wait_for(lambda: drv.status().stop_sequences > before, 2.0)
    assert wait_for(lambda: drv.status().state == "ok", 2.0)
    assert sim.mode == OIMode.SAFE
    assert drv.set_velocity(0.1, 0.0).sent


def test_a_lost_safe_command_is_sent_again_not_taken_for_a_refusal(rig):
    """The driver sends its stop sequence (Start, Safe, ...) after a mode change while
    frames keep coming; the Safe is lost (a lagging or lossy link). Passive with no
    hazard is not a refusal: the sequence is sent again, the robot reaches Safe and
    accepts commands (it used to stay latched in Passive, 'safe refused: unknown', for
    the rest of a loaded mission)."""
    sim, drv = rig
    before = drv.status().stop_sequences
    sim.lose_commands(131, 1)
    with sim._lock:             # another program on the bus: Full mode
        sim._model.mode = OIMode.FULL
    assert wait_for(lambda: drv.status().stop_sequences >= before + 2, 4.0), drv.status()
    assert wait_for(lambda: drv.status().state == "ok", 4.0), drv.status()
    st = drv.status()
    assert st.passive_reason is None and sim.mode == OIMode.SAFE
    assert [c.opcode for c in sim.command_log()].count(131) >= 2   # connect + the re-send
    drive_for(drv, 0.2, 0.0, 0.2)
    assert sim.wheel_speeds_mm_s()[0] > 0


def test_safe_refused_for_a_wheel_drop_is_latched_with_its_reason(rig):
    sim, drv = rig
    sim.set_wheel_drop(True)
    assert wait_for(lambda: drv.status().state == "passive", 2.0), drv.status()
    sim.stall_stream(0.5)                    # restart: Safe is sent, the OI refuses it
    assert wait_for(lambda: drv.status().stream_restarts >= 1, 3.0), drv.status()
    assert wait_for(lambda: drv.status().last_frame_age_s is not None
                    and drv.status().last_frame_age_s < 0.1, 3.0)
    st = drv.status()
    assert st.state == "passive" and "wheel drop" in st.passive_reason, st
    assert drv.set_velocity(0.1, 0.0).sent is False


def test_auto_resume_safe_returns_to_safe_once_the_cliff_is_gone():
    sim, drv = make(auto_resume_safe=True, auto_resume_delay_s=0.2, reconnect_period_s=0.1)
    try:
        drive_for(drv, 0.2, 0.0, 0.2)
        sim.set_cliff(True, "front_right")
        assert wait_for(lambda: drv.status().state == "passive", 1.0)
        time.sleep(0.5)  # hazard still present: no attempt
        st = drv.status()
        assert st.auto_resumes == 0 and st.state == "passive" and st.passive_for_s >= 0.5
        sim.set_cliff(False)
        assert wait_for(lambda: drv.status().state == "ok", 2.0), drv.status()
        st = drv.status()
        assert st.auto_resumes == 1 and st.stop_confirmed and st.passive_for_s is None
        assert sim.mode == OIMode.SAFE and sim.wheel_speeds_mm_s() == (0.0, 0.0)
        drive_for(drv, 0.2, 0.0, 0.2)
        assert sim.wheel_speeds_mm_s()[0] > 0
    finally:
        drv.close()
        sim.stop()


def test_passive_stays_latched_without_auto_resume(rig):
    sim, drv = rig
    assert drv.config.auto_resume_safe is False  # the default
    sim.set_wheel_drop(True, "left")
    assert wait_for(lambda: drv.status().state == "passive", 1.0)
    sim.set_wheel_drop(False, "left")
    time.sleep(1.5)
    st = drv.status()
    assert st.state == "passive" and st.auto_resumes == 0 and sim.mode == OIMode.PASSIVE
    assert drv.set_velocity(0.1, 0.0).reason == "passive: wheel drop"


def _turn_at(sim, drv, rate_rad_s, seconds):
    """Turn in place at a constant commanded rate; returns the true heading change (rad)."""
    total, last = 0.0, sim.pose()[2]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        drv.set_velocity(0.0, rate_rad_s)
        time.sleep(0.02)
        th = sim.pose()[2]
        total += wrap_angle(th - last)
        last = th
    drv.set_velocity(0.0, 0.0)
    time.sleep(0.05)
    return total + wrap_angle(sim.pose()[2] - last)


@pytest.mark.parametrize("speed_model", ["exact", "quantized"])
def test_create1_slow_turn_heading_survives_the_angle_truncation(speed_model):
    """The simulated Create 1 truncates and resets the angle at every read, as the real one
    does: a 20 deg/s turn read every 15 ms shows no rotation at all. With the angle read
    once a second and the requested wheel velocities in between, the heading is kept."""
    rate = math.radians(20.0)
    errors = {}
    for period in (0.0, 1.0):
        sim = CreateSimulator(CREATE1, seed=4, speed_model=speed_model).start()
        drv = CreateDriver(serial_transport_factory(sim.link_path, 57600, 0.02), CREATE1,
                           angle_read_period_s=period).start()
        try:
            assert drv.wait_connected(3.0), drv.status()
            true_turn = _turn_at(sim, drv, rate, 4.5)
            reads = drv.odometry().updates
            time.sleep(1.2)  # one more angle read after the stop
            assert drv.odometry().updates > reads
            errors[period] = abs(wrap_angle(drv.odometry().theta_rad - true_turn))
            assert true_turn > math.radians(80)
        finally:
            drv.close()
            sim.stop()
    assert errors[0.0] > math.radians(70)        # the libcreate way: the turn is lost
    assert errors[1.0] < math.radians(2.0), math.degrees(errors[1.0])


def test_reconfigure_changes_the_limits_of_the_running_driver(rig):
    sim, drv = rig
    drv.reconfigure(max_speed_mps=0.1)
    res = drv.set_velocity(2.0, 0.0)
    assert res.clamped and (res.left_mm_s, res.right_mm_s) == (100, 100)
    assert wait_for(lambda: sim.requested_wheel_speeds_mm_s() == (100, 100), 0.5)
    for bad in ({"max_wheel_speed_mm_s": 501}, {"max_speed_mps": -1.0}, {"baud": 57600}):
        with pytest.raises(HardwareConfigError):
            drv.reconfigure(**bad)
    assert drv.config.max_speed_mps == 0.1 and drv.config.baud == 115200
    drv.set_velocity(0.0, 0.0)
