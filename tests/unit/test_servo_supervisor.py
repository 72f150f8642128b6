"""PanServoSupervisor against ServoSimulator over a real pty: reboots, brown-outs,
adapter replugs, hardware errors."""
import math
import time

import pytest

from dhc_hardware.errors import HardwareConfigError, TransportError
from dhc_hardware.servo import control_table as ct
from dhc_hardware.servo.driver import PanServoDriver
from dhc_hardware.servo.simulator import ServoSimulator
from dhc_hardware.servo.supervisor import PanServoSupervisor
from dhc_hardware.servo.transport import serial_transport

ONE_COUNT = ct.RAD_PER_COUNT


def _poll_until(sup, pred, timeout_s=3.0, period_s=0.02):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        sup.poll()
        if pred():
            return True
        time.sleep(period_s)
    return pred()


@pytest.fixture
def rig(tmp_path):
    sim = ServoSimulator(link_path=tmp_path / "dxl", max_speed_rad_s=8.0, seed=3).start()

    def open_driver():
        return PanServoDriver(serial_transport(sim.port, timeout=0.005), timeout_s=0.03)

    sup = PanServoSupervisor(open_driver, profile_velocity_rad_s=3.0, health_check_period_s=0.2,
                             reconnect_period_s=0.05)
    sup.connect()
    yield sim, sup
    sup.close()
    sim.stop()


def test_goal_and_state(rig):
    sim, sup = rig
    assert sup.set_goal(0.7)
    assert _poll_until(sup, lambda: abs(sim.angle() - 0.7) < ONE_COUNT)
    state = sup.poll()
    assert state.position_rad == pytest.approx(0.7, abs=ONE_COUNT) and sup.status().state == "ok"
    with pytest.raises(HardwareConfigError):
        sup.set_goal(math.nan)
    assert sup.goal() == 0.7


@pytest.mark.parametrize("boot_time_s", [0.0, 0.3])
def test_brown_out_is_recovered_and_the_goal_held(rig, boot_time_s):
    """Without the supervisor the servo stays limp and ignores every later goal."""
    sim, sup = rig
    sup.set_goal(1.0)
    assert _poll_until(sup, lambda: abs(sim.angle() - 1.0) < ONE_COUNT)
    sim.brown_out(boot_time_s=boot_time_s)
    assert sim.register("torque_enable") == 0
    assert _poll_until(sup, lambda: sup.status().reboots_detected == 1, 3.0)
    assert sim.register("torque_enable") == 1
    assert sim.register("profile_velocity") == ct.rad_s_to_velocity_units(3.0)
    assert sim.register("goal_position") == ct.radians_to_counts(1.0)
    sup.set_goal(-0.4)
    assert _poll_until(sup, lambda: abs(sim.angle() + 0.4) < ONE_COUNT)
    st = sup.status()
    assert st.state == "ok" and st.reboots_detected == 1 and st.last_reboot_recovery_s < 1.0


def test_adapter_unplug_replug_is_recovered(rig):
    sim, sup = rig
    sup.set_goal(0.3)
    assert _poll_until(sup, lambda: abs(sim.angle() - 0.3) < ONE_COUNT)
    sim.unplug()
    assert _poll_until(sup, lambda: not sup.status().connected, 2.0)
    assert sup.status().state == "disconnected" and "port lost" in sup.status().last_error
    assert not sup.set_goal(-0.6)          # kept for later
    time.sleep(0.2)
    assert sim.angle() == pytest.approx(0.3, abs=ONE_COUNT)
    sim.replug()
    assert _poll_until(sup, lambda: sup.status().connected, 3.0)
    assert _poll_until(sup, lambda: abs(sim.angle() + 0.6) < ONE_COUNT)
    st = sup.status()
    assert st.reconnects == 1 and 0.2 <= st.last_reconnect_s < 3.0 and st.state == "ok"
    assert sim.counters().power_ups == 0   # the servo itself never restarted


def test_hardware_error_shutdown_is_reported_not_cleared(rig):
    sim, sup = rig
    sim.inject_hardware_error(ct.HW_ERROR_OVERLOAD)
    assert _poll_until(sup, lambda: sup.status().state == "hardware error", 2.0)
    assert sup.status().hardware_error == ct.HW_ERROR_OVERLOAD
    assert sim.register("torque_enable") == 0 and sup.status().reboots_detected == 0


def test_connect_failure_and_bad_arguments(tmp_path):
    def missing():
        return PanServoDriver(serial_transport(str(tmp_path / "none"), timeout=0.005))

    sup = PanServoSupervisor(missing)
    with pytest.raises(TransportError):
        sup.connect()
    assert sup.poll() is None and not sup.status().connected
    with pytest.raises(HardwareConfigError, match="never configured"):
        sup.set_goal(0.1)
    with pytest.raises(HardwareConfigError):
        PanServoSupervisor(missing, health_check_period_s=0)
    with pytest.raises(HardwareConfigError):
        PanServoSupervisor(None)
