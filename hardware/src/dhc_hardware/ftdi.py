"""FTDI USB-serial adapters: the latency timer.

The FTDI driver (ftdi_sio) holds received bytes for up to its latency timer (16 ms by
default) before passing a short packet to the host, so every servo reply -- a dozen
bytes -- waits up to 16 ms, and every Create stream frame too. 1 ms is the usual
setting for robot buses. Two ways, tried in this order:

1. write ``1`` to ``/sys/bus/usb-serial/devices/<ttyUSBn>/latency_timer`` (root, or the
   udev rule shipped in ``udev/99-dhc-serial.rules``, which sets it at plug-in);
2. the ``ASYNC_LOW_LATENCY`` serial flag (``TIOCSSERIAL``, pyserial's
   ``set_low_latency_mode``), which ftdi_sio turns into a 1 ms latency timer and which
   an ordinary user may set on a port they opened.

Neither works on a pty or a non-FTDI adapter; that is reported, not raised.
"""
import dataclasses
import logging
import os

logger = logging.getLogger(__name__)

DEFAULT_SYSFS_ROOT = "/sys"
FTDI_DEFAULT_LATENCY_MS = 16


@dataclasses.dataclass(frozen=True)
class LatencyResult:
    """Outcome of :func:`set_low_latency`.

    Attributes
    ----------
    path : str
        The latency_timer file looked at.
    before_ms, after_ms : int or None
        Its value before / after (None if there is no such file).
    method : str or None
        ``"already"``, ``"sysfs"``, ``"ioctl"``, or None when nothing worked.
    message : str
        What happened, for logs and diagnostics.
    """

    path: str
    before_ms: int | None
    after_ms: int | None
    method: str | None
    message: str

    @property
    def ok(self):
        """True if the port ends with a latency timer of at most the target (or the
        ioctl was accepted)."""
        return self.method is not None


def latency_timer_path(port, sysfs_root=DEFAULT_SYSFS_ROOT):
    """The sysfs latency_timer file of ``port`` (a /dev/serial/by-id or udev link is
    resolved to the real ``ttyUSBn``)."""
    device = os.path.basename(os.path.realpath(os.fspath(port)))
    return os.path.join(os.fspath(sysfs_root), "bus", "usb-serial", "devices", device,
                        "latency_timer")


def _read_ms(path):
    try:
        with open(path) as fh:
            return int(fh.read().strip())
    except (OSError, ValueError):
        return None


def set_low_latency(port, serial_port=None, sysfs_root=DEFAULT_SYSFS_ROOT, target_ms=1):
    """Lower the FTDI latency timer of ``port`` to ``target_ms`` where the OS allows it.

    Parameters
    ----------
    port : str
        Device path as opened.
    serial_port : serial.Serial, optional
        The open port, for the ``ASYNC_LOW_LATENCY`` fall-back.
    sysfs_root : str
        Root of sysfs (tests and simulators use a directory of their own).
    target_ms : int
        Wanted latency, ms.

    Returns
    -------
    LatencyResult
        Never raises.
    """
    path = latency_timer_path(port, sysfs_root)
    before = _read_ms(path)
    if before is not None and before <= target_ms:
        return LatencyResult(path, before, before, "already", f"latency timer already {before} ms")
    failure = "no latency_timer in sysfs (not a usb-serial adapter)"
    if before is not None:
        try:
            with open(path, "w") as fh:
                fh.write(f"{target_ms}\n")
            after = _read_ms(path)
            if after is not None and after <= target_ms:
                return LatencyResult(path, before, after, "sysfs",
                                     f"latency timer {before} -> {after} ms (sysfs)")
            failure = f"sysfs write kept {after} ms"
        except OSError as exc:
            failure = f"cannot write {path}: {exc.strerror or exc}"
    setter = getattr(serial_port, "set_low_latency_mode", None)
    if setter is not None:
        try:
            setter(True)
            after = _read_ms(path)
            return LatencyResult(path, before, after, "ioctl",
                                 f"ASYNC_LOW_LATENCY set ({failure}); latency timer now "
                                 f"{'unknown' if after is None else after} ms")
        except (OSError, ValueError, AttributeError, NotImplementedError) as exc:
            failure += f"; ASYNC_LOW_LATENCY refused: {exc}"
    return LatencyResult(path, before, before, None, failure)


def apply_low_latency(port, serial_port, sysfs_root=DEFAULT_SYSFS_ROOT):
    """:func:`set_low_latency`, logged, stored as ``serial_port.dhc_latency``; returns it."""
    result = set_low_latency(port, serial_port, sysfs_root)
    if result.before_ms is not None and not result.ok:
        logger.warning("%s: FTDI latency timer left at %s ms (%s): every reply waits up to "
                       "that long; install udev/99-dhc-serial.rules", port, result.before_ms,
                       result.message)
    else:
        logger.info("%s: %s", port, result.message)
    try:
        serial_port.dhc_latency = result
    except AttributeError:
        pass
    return result
