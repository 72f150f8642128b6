"""Benchmarks of the pan servo stack on the pty simulator (see bench/run.py for the format).

Recovery times are measured with the supervisor polled at the servo_driver node's default
rate (joint_states, 20 Hz) and its default health / reconnect periods.
"""
import statistics
import tempfile
import time

import serial

from dhc_hardware.servo import control_table as ct
from dhc_hardware.servo import protocol as p
from dhc_hardware.servo.driver import PanServoDriver
from dhc_hardware.servo.simulator import ServoSimulator
from dhc_hardware.servo.supervisor import PanServoSupervisor
from dhc_hardware.servo.transport import serial_transport

POLL_PERIOD_S = 0.05          # servo_driver publish_rate_hz = 20
HEALTH_PERIOD_S = 0.5         # servo_driver health_check_period_s
RECONNECT_PERIOD_S = 1.0      # servo_driver reconnect_period_s
KNOWN = {ct.GOAL_POSITION.address: 2048 + 300, ct.PROFILE_VELOCITY.address: 77,
         ct.PROFILE_ACCELERATION.address: 33, ct.BY_NAME["velocity_limit"].address: 350}


def _naive_read(ser, address, size, timeout_s=0.05):
    """The pre-issue-11 transaction: discard input, send, take the first status of the
    right size (no resync)."""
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


def _count_wrong(read, n):
    wrong = answered = 0
    addresses = list(KNOWN)
    for k in range(n):
        a = addresses[k % len(addresses)]
        value = read(a)
        if value is not None:
            answered += 1
            wrong += value != KNOWN[a]
    return wrong, answered


def bench_servo_late_replies(n_reads=1500, late_fraction=0.05, late_by_s=0.08):
    """Wrong values returned by reads of four 4-byte registers while 5 % of the replies
    come 80 ms late (timeout 50 ms): the driver vs the first-reply-of-the-right-size
    transaction the driver used before (same simulator seed, same run)."""
    with tempfile.TemporaryDirectory() as tmp:
        with ServoSimulator(link_path=f"{tmp}/dxl", seed=11) as sim:
            with PanServoDriver(serial_transport(sim.port, timeout=0.005), timeout_s=0.05) as drv:
                drv.configure()
                drv.write_item(ct.GOAL_POSITION, KNOWN[ct.GOAL_POSITION.address])
                drv.write_item(ct.PROFILE_VELOCITY, 77)
                drv.write_item(ct.PROFILE_ACCELERATION, 33)
                sim.set_late_replies(late_fraction, late_by_s)
                t0 = time.perf_counter()
                wrong, answered = _count_wrong(
                    lambda a: int.from_bytes(drv.read(a, 4), "little", signed=True), n_reads)
                elapsed = time.perf_counter() - t0
                st = drv.status()
                late_ours = sim.counters().replies_late
            with serial.Serial(sim.port, timeout=0.005) as ser:
                before = sim.counters().replies_late
                naive_wrong, naive_answered = _count_wrong(lambda a: _naive_read(ser, a, 4), n_reads)
                late_naive = sim.counters().replies_late - before
    return {
        "measured": {"reads": n_reads, "answered": answered, "wrong_values": wrong,
                     "wrong_value_rate": wrong / n_reads, "late_replies": late_ours,
                     "timeouts": st.timeouts, "resyncs": st.resyncs, "stale_replies_skipped": st.stale_replies,
                     "mean_read_time_ms": 1e3 * elapsed / n_reads},
        "baseline": {"first_reply_of_right_size_wrong_values": naive_wrong,
                     "wrong_value_rate": naive_wrong / n_reads, "answered": naive_answered,
                     "late_replies": late_naive},
        "ratio": naive_wrong / max(wrong, 1),
        "ratio_meaning": "wrong values of the pre-fix transaction / wrong values of the driver "
                         "(denominator floored at 1), same fault, same run",
        "target": "0 wrong values with 5 % late replies",
        "met": wrong == 0 and answered == n_reads,
    }


def _supervised(tmp, **sim_kw):
    sim = ServoSimulator(link_path=f"{tmp}/dxl", seed=5, **sim_kw).start()
    sup = PanServoSupervisor(lambda: PanServoDriver(serial_transport(sim.port, timeout=0.005)),
                             profile_velocity_rad_s=3.0, health_check_period_s=HEALTH_PERIOD_S,
                             reconnect_period_s=RECONNECT_PERIOD_S)
    sup.connect()
    return sim, sup


def _poll_until(sup, pred, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        t = time.monotonic()
        sup.poll()
        if pred():
            return time.monotonic()
        time.sleep(max(0.0, POLL_PERIOD_S - (time.monotonic() - t)))
    raise TimeoutError("not recovered")


def bench_servo_recovery(rounds=8, boot_time_s=0.1):
    """Time until the pan servo is configured again and holds its goal, polled like the
    node: after a brown-out (servo silent for ``boot_time_s`` while booting, then torque
    off, RAM at defaults) and after the adapter is replugged (from the replug)."""
    goal_counts = ct.radians_to_counts(0.8)
    reboot_s, replug_s, detect_to_done = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        sim, sup = _supervised(tmp)
        try:
            sup.set_goal(0.8)

            def recovered():
                return (sim.register("torque_enable") == 1
                        and sim.register("goal_position") == goal_counts
                        and sim.register("profile_velocity") == ct.rad_s_to_velocity_units(3.0))

            _poll_until(sup, recovered, 5.0)
            for k in range(rounds):
                time.sleep(POLL_PERIOD_S * (k % 4) / 4)  # vary the phase against the polls
                t0 = time.monotonic()
                sim.brown_out(boot_time_s)
                _poll_until(sup, lambda: sim.register("torque_enable") == 0 or True, 0.1)
                t1 = _poll_until(sup, recovered, 5.0)
                reboot_s.append(t1 - t0)
                detect_to_done.append(sup.status().last_reboot_recovery_s)
            for k in range(rounds):
                sim.unplug()
                _poll_until(sup, lambda: not sup.status().connected, 5.0)
                out_until = time.monotonic() + 0.3 + 0.13 * k  # vary the phase against the
                _poll_until(sup, lambda: time.monotonic() >= out_until, 5.0)  # reconnect period
                t0 = time.monotonic()
                sim.replug()
                t1 = _poll_until(sup, lambda: sup.status().connected and recovered(), 5.0)
                replug_s.append(t1 - t0)
            st = sup.status()
        finally:
            sup.close()
            sim.stop()
    med = statistics.median
    return {
        "measured": {"brown_out_to_recovered_median_s": med(reboot_s),
                     "brown_out_to_recovered_max_s": max(reboot_s),
                     "detection_to_configured_median_s": med(detect_to_done),
                     "boot_time_s": boot_time_s,
                     "replug_to_recovered_median_s": med(replug_s),
                     "replug_to_recovered_max_s": max(replug_s),
                     "reboots_detected": st.reboots_detected, "reconnects": st.reconnects,
                     "poll_period_s": POLL_PERIOD_S, "health_check_period_s": HEALTH_PERIOD_S,
                     "reconnect_period_s": RECONNECT_PERIOD_S},
        "baseline": None,
        "ratio": None,
        "ratio_meaning": "no baseline: before the fix the servo never recovered (goals ignored "
                         "after a reboot; TransportError until the node was restarted)",
        "target": "recovered after every brown-out and replug; within boot time + 0.5 s "
                  "(reboot) and reconnect_period_s + 0.5 s (replug)",
        "met": (st.reboots_detected == rounds and st.reconnects == rounds
                and max(reboot_s) <= boot_time_s + 0.5 and max(replug_s) <= RECONNECT_PERIOD_S + 0.5),
    }


def bench_servo_ftdi_latency(n=200):
    """Servo transaction time through an emulated FTDI adapter: latency timer at its
    16 ms default vs the 1 ms that serial_transport sets (sysfs)."""
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        with ServoSimulator(link_path=f"{tmp}/dxl", ftdi_sysfs_root=f"{tmp}/sys") as sim:
            for name, low in (("default_16ms", False), ("low_latency", True)):
                ser = serial_transport(sim.port, timeout=0.002, low_latency=low,
                                       sysfs_root=f"{tmp}/sys")
                with PanServoDriver(ser) as drv:
                    drv.ping()
                    samples = []
                    for _ in range(n):
                        t0 = time.perf_counter()
                        drv.motion_state()
                        samples.append(time.perf_counter() - t0)
                times[name] = (statistics.median(samples), sim.counters().latency_ms)
    ours, base = times["low_latency"][0], times["default_16ms"][0]
    return {
        "measured": {"motion_read_median_ms": 1e3 * ours, "latency_timer_ms": times["low_latency"][1]},
        "baseline": {"motion_read_median_ms": 1e3 * base, "latency_timer_ms": times["default_16ms"][1]},
        "ratio": base / ours,
        "ratio_meaning": "median motion_state() time with the 16 ms latency timer / with 1 ms",
        "target": "latency timer set to 1 ms where the OS allows it",
        "met": times["low_latency"][1] == 1,
    }
