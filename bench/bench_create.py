"""Benchmarks of the iRobot Create stack (see bench/run.py for the result format)."""
import math
import random
import statistics
import time

from dhc_hardware.create.driver import DEFAULT_STREAM_IDS, CreateDriver
from dhc_hardware.create.odometry import wrap_angle
from dhc_hardware.create.packets import CREATE1, CREATE2, STREAM_HEADER, build_stream_frame, \
    packet_table
from dhc_hardware.create.simulator import CreateSimulator
from dhc_hardware.create.stream_parser import StreamParser
from dhc_hardware.create.transport import serial_transport_factory

TARGET_MB_S = 1.0


def _realistic_stream(n_frames=25000, garbage_fraction=0.01, seed=0):
    """Frames of the driver's default Create 2 stream with ~1 % of the bytes line noise.

    Values evolve like a driving robot (encoders counting, battery draining); garbage
    comes in bursts of 1-40 random bytes (19s included) between or inside frames.
    """
    rng = random.Random(seed)
    ids = DEFAULT_STREAM_IDS[CREATE2]
    table = packet_table(CREATE2)
    values = {p: 0 for p in table.expand(100)}
    values.update({22: 15800, 23: -400, 24: 25, 25: 2500, 26: 2696, 35: 2, 41: 200, 42: 180})
    out = bytearray()
    garbage = 0
    left = right = 0
    for k in range(n_frames):
        left = ((left + 7 + 0x8000) & 0xFFFF) - 0x8000
        right = ((right + 8 + 0x8000) & 0xFFFF) - 0x8000
        values.update({43: left, 44: right, 7: rng.random() < 0.01, 25: 2500 - k // 1000,
                       23: -400 - rng.randrange(50)})
        frame = build_stream_frame(ids, values)
        if rng.random() < garbage_fraction * len(frame) / 20.5:
            junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40)))
            garbage += len(junk)
            cut = rng.randrange(len(frame)) if rng.random() < 0.5 else 0
            frame = frame[:cut] + junk + frame[cut:]
        out += frame
    return bytes(out), garbage, ids


class NaiveParser:
    """Reference byte-by-byte state machine (what a straightforward port of the spec does)."""

    def __init__(self, table):
        self.table = table
        self.state = 0
        self.buf = bytearray()
        self.n = 0
        self.good = 0

    def feed(self, data):
        out = []
        for b in data:
            self._byte(b, out)
        return out

    def _byte(self, b, out):
        if self.state == 0:
            if b == STREAM_HEADER:
                self.buf = bytearray([b])
                self.state = 1
        elif self.state == 1:
            self.buf.append(b)
            self.n = b
            self.state = 2
        else:
            self.buf.append(b)
            if len(self.buf) == self.n + 3:
                frame = self._decode(self.buf)
                if frame is None:  # resync: re-scan everything after the false header
                    rest = bytes(self.buf[1:])
                    self.state = 0
                    for x in rest:
                        self._byte(x, out)
                    return
                out.append(frame)
                self.good += 1
                self.state = 0

    def _decode(self, frame):
        if sum(frame) & 0xFF:
            return None
        values = {}
        i, stop = 2, len(frame) - 1
        while i < stop:
            pid = frame[i]
            size = self.table.sizes[pid]
            if size == 0 or i + 1 + size > stop:
                return None
            spec = self.table.spec(pid)
            if spec.is_group:
                values.update(self.table.decode(pid, frame[i + 1:i + 1 + size]))
            else:
                values[pid] = int.from_bytes(frame[i + 1:i + 1 + size], "big", signed=spec.signed)
            i += 1 + size
        return values


def _throughput(make_parser, data, chunk=4096, repeats=3):
    best = float("inf")
    frames = 0
    for _ in range(repeats):
        parser = make_parser()
        t0 = time.perf_counter()
        n = 0
        for i in range(0, len(data), chunk):
            n += len(parser.feed(data[i:i + chunk]))
        best = min(best, time.perf_counter() - t0)
        frames = n
    return len(data) / best / 1e6, frames


def bench_create_stream_parser():
    """Throughput of StreamParser (expected-id fast path and generic) vs a naive parser."""
    data, garbage, ids = _realistic_stream()
    table = packet_table(CREATE2)
    ours, frames_ours = _throughput(lambda: StreamParser(CREATE2, ids), data)
    generic, frames_generic = _throughput(lambda: StreamParser(CREATE2), data)
    naive, frames_naive = _throughput(lambda: NaiveParser(table), data, repeats=1)
    return {
        "measured": {"throughput_MB_s": ours, "generic_mode_throughput_MB_s": generic,
                     "stream_bytes": len(data), "garbage_bytes": garbage,
                     "garbage_fraction": garbage / len(data), "frames_recovered": frames_ours,
                     "frames_recovered_generic": frames_generic},
        "baseline": {"naive_byte_by_byte_MB_s": naive, "frames_recovered": frames_naive},
        "ratio": ours / naive,
        "ratio_meaning": "StreamParser (expected ids) throughput / naive byte-by-byte parser "
                         "throughput, same bytes, same run (>1: ours faster)",
        "target": f">= {TARGET_MB_S} MB/s of realistic OI stream bytes (~1% garbage)",
        "met": ours >= TARGET_MB_S,
    }


def _wait(pred, timeout_s, step_s=0.0005):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step_s)
    return pred()


class _TimedFactory:
    """serial_transport_factory that records when it last opened the port."""

    def __init__(self, port, baud):
        self._factory = serial_transport_factory(port, baud, 0.02)
        self.opened_t = None

    def __call__(self):
        t = self._factory()
        self.opened_t = time.monotonic()
        return t


def bench_create_reconnect_stop(n_reconnects=12):
    """Time from a replugged cable to the driver's confirmed stop (Create 2, pty simulator).

    Each round drives at (-500, 200) mm/s, cuts the link after 3 bytes of a Drive Direct
    (the cut that left the robot driving before the fix), replugs, and measures: replug ->
    port open (the driver's reconnect poll), port open -> first valid frame, port open ->
    stop confirmed (flush + Start + Safe + stop + a frame showing the nonce).
    """
    sim = CreateSimulator(CREATE2, seed=5).start()
    factory = _TimedFactory(sim.link_path, 115200)
    reconnect_period = 0.05
    drv = CreateDriver(factory, CREATE2, reconnect_period_s=reconnect_period).start()
    replug_to_stop, open_to_stop, open_to_frame, stopped = [], [], [], 0
    try:
        assert drv.wait_connected(3.0), drv.status()
        for _ in range(n_reconnects):
            end = time.monotonic() + 0.1
            while time.monotonic() < end:
                drv.set_velocity(-0.15, -2.98)
                time.sleep(0.02)
            frames = drv.status().good_frames
            sim.cut_link(3, opcode=145)
            drv.set_velocity(-0.15, -2.98)
            assert _wait(lambda: not sim.is_plugged and not drv.status().connected, 2.0)
            frames = drv.status().good_frames
            t0 = time.monotonic()
            sim.replug()
            assert _wait(lambda: drv.status().good_frames > frames, 3.0)
            t_frame = time.monotonic()
            assert _wait(lambda: drv.status().state == "ok", 3.0), drv.status()
            t_ok = time.monotonic()
            replug_to_stop.append(t_ok - t0)
            open_to_stop.append(t_ok - factory.opened_t)
            open_to_frame.append(t_frame - factory.opened_t)
            stopped += sim.wheel_speeds_mm_s() == (0.0, 0.0) and sim.pending_command() == b""
    finally:
        drv.close()
        sim.stop()
    med = statistics.median
    return {
        "measured": {"replug_to_confirmed_stop_median_s": med(replug_to_stop),
                     "replug_to_confirmed_stop_max_s": max(replug_to_stop),
                     "port_open_to_confirmed_stop_median_s": med(open_to_stop),
                     "port_open_to_confirmed_stop_max_s": max(open_to_stop),
                     "reconnect_poll_period_s": reconnect_period,
                     "rounds": n_reconnects, "rounds_ending_stopped": stopped},
        "baseline": {"port_open_to_first_frame_median_s": med(open_to_frame)},
        "ratio": med(open_to_stop) / med(open_to_frame),
        "ratio_meaning": "port open -> confirmed stop / port open -> first stream frame (the "
                         "cost of flushing and confirming over taking the first frame as 'connected')",
        "target": "robot stopped after every reconnect; stop confirmed <= 0.2 s after the port opens",
        "met": stopped == n_reconnects and med(open_to_stop) <= 0.2,
    }


def _create1_turn(rate_deg_s, speed_model, angle_read_period_s, seed=8):
    """One full turn in place on a simulated Create 1 (angle truncated and reset at every
    read); returns (true turn deg, odometry turn deg, turn duration s, frames, stream
    restarts: a stall of the shared machine long enough for 'no feedback')."""
    frames = []
    sim = CreateSimulator(CREATE1, seed=seed, speed_model=speed_model).start()
    drv = CreateDriver(serial_transport_factory(sim.link_path, 57600, 0.02), CREATE1,
                       angle_read_period_s=angle_read_period_s,
                       on_sensor_state=lambda st: frames.append(st)).start()
    try:
        assert drv.wait_connected(3.0), drv.status()
        time.sleep(1.1)
        true_total = odom_total = 0.0
        last_true, last_odom = sim.pose()[2], drv.odometry().theta_rad
        frames.clear()

        def sample():
            nonlocal true_total, odom_total, last_true, last_odom
            th, od = sim.pose()[2], drv.odometry().theta_rad
            true_total += wrap_angle(th - last_true)
            odom_total += wrap_angle(od - last_odom)
            last_true, last_odom = th, od

        rate = math.radians(rate_deg_s)
        t0 = time.monotonic()
        while abs(true_total) < 2 * math.pi:
            drv.set_velocity(0.0, rate)
            time.sleep(0.02)
            sample()
        drv.set_velocity(0.0, 0.0)
        duration = time.monotonic() - t0
        end = time.monotonic() + max(1.2, 1.2 * angle_read_period_s)  # a read after the stop
        while time.monotonic() < end:
            time.sleep(0.02)
            sample()
        return (math.degrees(true_total), math.degrees(odom_total), duration, list(frames),
                drv.status().stream_restarts)
    finally:
        drv.close()
        sim.stop()


def _offline_headings(frames, wheel_base_m=0.258):
    """Heading (deg) from the same frames by the single sources: requested wheel velocities
    (41/42) integrated over the frame arrival times, and the slow angle reads alone."""
    requested = angle_only = 0.0
    prev = None
    for st in frames:
        if prev is not None:
            dt = st.stamp_s - prev.stamp_s
            requested += math.degrees((prev.requested_right_velocity_mm_s
                                       - prev.requested_left_velocity_mm_s) * 1e-3
                                      / wheel_base_m * dt)
        prev = st
        if st.angle_deg is not None:  # each read: the turn since the previous read
            angle_only += st.angle_deg
    return requested, angle_only


def bench_create1_heading(rates_deg_s=(20.0, 90.0), speed_models=("exact", "quantized")):
    """Create 1 heading error per 360 deg of turning in place, before / after the fix.

    The simulated Create 1 truncates the angle packet (20) to whole degrees and resets it
    at every read, like the real robot. Before: packet 20 in every 15 ms frame
    (``angle_read_period_s=0``, the libcreate way). After: packet 20 read once a second,
    the heading in between predicted from the requested wheel velocities with a learned
    gain and each read's truncation interval (``Create1HeadingOdometry``). Also from the
    after-run's frames: requested velocities alone and slow angle reads alone. Speed
    models: ``exact`` (wheels run as requested) and ``quantized`` (28.5 mm/s bands
    observed on a Create 2: a 20 deg/s request runs at 30 deg/s).
    """
    measured = {"stream_restarts": 0}
    worst_after = worst_before = 0.0
    for model in speed_models:
        for rate in rates_deg_s:
            key = f"{model}_{rate:g}deg_s"
            true_b, odom_b, _, _, restarts_b = _create1_turn(rate, model, 0.0)
            true_a, odom_a, duration, frames, restarts_a = _create1_turn(rate, model, 1.0)
            measured["stream_restarts"] += restarts_a + restarts_b
            requested, angle_only = _offline_headings(frames)
            per_turn = 360.0 / abs(true_a)
            measured[f"{key}_true_rate_deg_s"] = true_a / duration
            measured[f"{key}_before_error_deg_per_turn"] = abs(odom_b - true_b) * 360.0 / abs(true_b)
            measured[f"{key}_after_error_deg_per_turn"] = abs(odom_a - true_a) * per_turn
            measured[f"{key}_requested_velocity_only_error_deg_per_turn"] = \
                abs(requested - true_a) * per_turn
            measured[f"{key}_angle_read_1s_only_error_deg_per_turn"] = \
                abs(angle_only - true_a) * per_turn
            worst_after = max(worst_after, measured[f"{key}_after_error_deg_per_turn"])
            worst_before = max(worst_before, measured[f"{key}_before_error_deg_per_turn"])
    return {
        "measured": measured,
        "baseline": {"worst_before_error_deg_per_turn": worst_before},
        "ratio": worst_before / max(worst_after, 1e-9),
        "ratio_meaning": "worst heading error per 360 deg before / after (same rates, same run)",
        "target": "residual heading error per 360 deg at 20 and 90 deg/s reported; "
                  "after <= 5 deg per turn",
        "met": worst_after <= 5.0,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(bench_create_stream_parser(), indent=2))
