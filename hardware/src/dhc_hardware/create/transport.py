"""Serial transport factory for a real Create (pyserial), injected into the driver."""
from __future__ import annotations

import math

from dhc_hardware.create.protocol import BAUD_RATES
from dhc_hardware.errors import HardwareConfigError, TransportError
from dhc_hardware.ftdi import DEFAULT_SYSFS_ROOT, apply_low_latency


def serial_transport_factory(port, baud=115200, timeout=0.02, write_timeout=0.5, exclusive=True,
                             low_latency=True, sysfs_root=DEFAULT_SYSFS_ROOT):
    """Return a zero-argument callable that opens ``port`` with pyserial.

    Parameters
    ----------
    port : str
        Device path, e.g. ``/dev/ttyUSB0``, a ``/dev/serial/by-id/...`` link or a
        simulator's ``link_path``. Re-resolved on every call, so a replugged device
        behind a stable link is found again.
    baud : int
        115200 for a Create 2, 57600 for a Create 1 (their defaults).
    timeout : float
        Read timeout in seconds (the driver's loop period when no data arrives).
    write_timeout : float
        Write timeout in seconds; a stuck write raises (the driver reconnects).
    exclusive : bool
        Lock the port (flock) so that two drivers cannot share one robot.
    low_latency : bool
        Lower the FTDI latency timer of the Create cable to 1 ms where the OS allows
        it (:func:`dhc_hardware.ftdi.set_low_latency`): stream frames and the stop
        confirmation are not held up to 16 ms in the adapter.
    sysfs_root : str
        Where sysfs is.

    Returns
    -------
    callable
        ``factory() -> serial.Serial`` opened 8N1 without flow control; raises
        :class:`~dhc_hardware.errors.TransportError` if the port cannot be opened.
    """
    if not isinstance(port, str) or not port:
        raise HardwareConfigError(f"port: expected a device path, got {port!r}")
    if baud not in BAUD_RATES:
        raise HardwareConfigError(f"baud: {baud!r} is not one of {BAUD_RATES}")
    for name, value in (("timeout", timeout), ("write_timeout", write_timeout)):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise HardwareConfigError(f"{name}: must be a number of seconds > 0, got {value!r}")

    def factory():
        import serial  # imported here so that the protocol modules work without pyserial

        try:
            ser = serial.Serial(port=port, baudrate=baud, bytesize=serial.EIGHTBITS,
                                parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                                timeout=timeout, write_timeout=write_timeout, xonxoff=False,
                                rtscts=False, dsrdtr=False, exclusive=exclusive)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TransportError(f"cannot open {port}: {exc}") from exc
        if low_latency:
            apply_low_latency(port, ser, sysfs_root)
        return ser

    factory.port = port
    factory.baud = baud
    return factory
