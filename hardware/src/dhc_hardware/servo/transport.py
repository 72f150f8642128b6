"""Serial transport for a real Dynamixel bus (U2D2 / USB2Dynamixel adapter)."""
import logging

import serial

from dhc_hardware.errors import HardwareConfigError, TransportError
from dhc_hardware.ftdi import DEFAULT_SYSFS_ROOT, apply_low_latency

logger = logging.getLogger(__name__)

DEFAULT_BAUD = 57600
"""X-series factory baud rate (Baud Rate (8) = 1)."""
X_SERIES_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)


def serial_transport(port, baud=DEFAULT_BAUD, timeout=0.01, exclusive=True, low_latency=True,
                     sysfs_root=DEFAULT_SYSFS_ROOT):
    """Open the serial port of a Dynamixel bus, 8N1, no flow control.

    Parameters
    ----------
    port : str
        Device path, preferably stable: ``/dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter_...``
        (a U2D2 is an FTDI FT232H). The user must be in the ``dialout`` group.
    baud : int
        Line rate, bit/s; one of the X-series rates (default 57600).
    timeout : float
        Read timeout of one ``read()`` call, s. Must be finite and positive and
        should not exceed the driver's ``timeout_s``: the driver polls with it.
    exclusive : bool
        Lock the port (flock): a second program (or node) opening the bus fails
        with TransportError instead of interleaving packets with ours.
    low_latency : bool
        Lower an FTDI adapter's latency timer to 1 ms where the OS allows it
        (:func:`dhc_hardware.ftdi.set_low_latency`; the result is the returned port's
        ``dhc_latency``).
    sysfs_root : str
        Where sysfs is (simulators emulate an adapter's latency timer elsewhere).

    Returns
    -------
    serial.Serial
        Open port (``read``/``write``/``reset_input_buffer``/``close``).

    Raises
    ------
    HardwareConfigError
        Unsupported baud or timeout.
    TransportError
        The port cannot be opened (missing, locked by another program, permission
        denied).
    """
    if baud not in X_SERIES_BAUDS:
        raise HardwareConfigError(f"baud={baud} not an X-series rate {X_SERIES_BAUDS}")
    if timeout is None or not timeout > 0:
        raise HardwareConfigError(f"timeout={timeout} must be a positive number of seconds")
    try:
        ser = serial.Serial(port=port, baudrate=baud, bytesize=serial.EIGHTBITS,
                            parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                            timeout=timeout, write_timeout=1.0, exclusive=exclusive)
    except (serial.SerialException, OSError) as exc:
        raise TransportError(f"cannot open Dynamixel port {port!r}: {exc}") from exc
    if low_latency:
        apply_low_latency(port, ser, sysfs_root)
    logger.info("opened Dynamixel bus %s at %d baud", port, baud)
    return ser
