"""FTDI latency timer and exclusive ports, on ptys and an emulated sysfs."""
import os

import pytest

from dhc_hardware.create.transport import serial_transport_factory
from dhc_hardware.errors import TransportError
from dhc_hardware.ftdi import latency_timer_path, set_low_latency
from dhc_hardware.servo.driver import PanServoDriver
from dhc_hardware.servo.simulator import ServoSimulator
from dhc_hardware.servo.transport import serial_transport


def test_latency_timer_path_resolves_links(tmp_path):
    link = tmp_path / "dhc_servo"
    os.symlink("/dev/ttyUSB3", link)
    assert latency_timer_path(link, "/sys") == "/sys/bus/usb-serial/devices/ttyUSB3/latency_timer"


def test_servo_transport_lowers_the_emulated_latency_timer(tmp_path):
    """The simulator emulates an FTDI adapter (replies held by its 16 ms latency timer);
    opening the port through serial_transport sets it to 1 ms."""
    root = tmp_path / "sys"
    with ServoSimulator(link_path=tmp_path / "dxl", ftdi_sysfs_root=root) as sim:
        path = latency_timer_path(sim.port, root)
        assert open(path).read().strip() == "16"
        ser = serial_transport(sim.port, timeout=0.005, sysfs_root=root)
        with PanServoDriver(ser) as drv:
            assert open(path).read().strip() == "1"
            assert ser.dhc_latency.method == "sysfs"
            assert (ser.dhc_latency.before_ms, ser.dhc_latency.after_ms) == (16, 1)
            drv.ping()
            assert sim.counters().latency_ms == 1
        again = set_low_latency(sim.port, sysfs_root=root)
        assert again.method == "already"


def test_latency_not_settable_is_reported_not_raised(tmp_path):
    root = tmp_path / "sys"
    with ServoSimulator(link_path=tmp_path / "dxl") as sim:
        ser = serial_transport(sim.port, timeout=0.005, sysfs_root=root)  # no sysfs entry
        try:
            res = ser.dhc_latency
            assert res.method is None and "not a usb-serial" in res.message
            assert "ASYNC_LOW_LATENCY refused" in res.message  # a pty has no serial flags
        finally:
            ser.close()
        # a latency_timer that cannot be written (here a directory): the ioctl is tried
        os.makedirs(latency_timer_path(sim.port, root) + "/x")
        res = set_low_latency(sim.port, sysfs_root=root)
        assert res.method is None and res.before_ms is None


def test_ports_are_opened_exclusively(tmp_path):
    with ServoSimulator(link_path=tmp_path / "dxl") as sim:
        first = serial_transport(sim.port, timeout=0.005)
        try:
            with pytest.raises(TransportError, match="lock"):
                serial_transport(sim.port, timeout=0.005)
            with pytest.raises(TransportError, match="lock"):
                serial_transport_factory(sim.port)()
        finally:
            first.close()
        serial_transport(sim.port, timeout=0.005).close()  # free again
