"""iRobot Create driver: connection, sensor stream, odometry, safe velocity control.

The driver never opens a serial port itself: it is given a ``transport_factory``,
a zero-argument callable returning an open pyserial-``Serial``-like object
(``read``, ``write``, ``close``, ``in_waiting``, ``reset_input_buffer``; a
``timeout`` attribute, if present, is set to ``read_timeout_s``). Use
:func:`dhc_hardware.create.transport.serial_transport_factory` for hardware.

Connect sequence: 256 zero bytes (:func:`~dhc_hardware.create.protocol.flush`: they
complete a command that a dying link cut off, which the robot's OI would otherwise
still be waiting for), Start (128), Safe (131) -- never Full --, Drive Direct (0, 0),
Drive (0 mm/s, radius ``nonce``) and Stream (148) of ``stream_packet_ids``. After every
(re)connect and every OI mode change the wheel state is unknown: velocity commands are
refused until a stream frame shows Safe mode, requested velocities 0 (packets 39, 41,
42) and the requested radius (packet 40) equal to the nonce of the last stop sequence,
i.e. a frame generated after the robot executed the stop. A background thread parses
the stream, integrates odometry and supervises:

* deadman: zero wheel speeds once no :meth:`CreateDriver.set_velocity` came for
  ``deadman_timeout_s``;
* Passive fall-back (packet 35 == 1 after Safe was confirmed: wheel drop, cliff,
  charger): commands are refused until :meth:`CreateDriver.resume_safe`;
* Safe refused (Passive after the mode sequence): latched with its reason only for a
  wheel drop, a cliff or a charger, the conditions for which the OI refuses Safe; Passive
  with none of them is a Safe command not executed yet, and the sequence is re-sent every
  ``reconnect_period_s``;
* no feedback (no valid frame for ``feedback_timeout_s``): wheels zeroed, commands
  refused, and every ``reconnect_period_s`` the mode/stream sequence is re-sent;
* transport errors (``OSError`` on read / write): the port is closed and
  ``transport_factory`` retried every ``reconnect_period_s``. If the robot was still
  streaming when the port came back (a cable glitch) odometry continues from the
  encoders across the gap; otherwise (robot rebooted / OI off) it re-latches.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import random
import threading
import time

from dhc_hardware.create import protocol
from dhc_hardware.create.odometry import WHEEL_BASE_M, Create1HeadingOdometry, \
    DistanceAngleOdometry, EncoderOdometry
from dhc_hardware.create.packets import CREATE1, CREATE2, OIMode, decode_sensor_state, \
    expand_ids, packet_table, validate_model
from dhc_hardware.create.stream_parser import StreamParser
from dhc_hardware.errors import PORT_ERRORS, DeviceStateError, HardwareConfigError

logger = logging.getLogger(__name__)

DEFAULT_STREAM_IDS = {
    CREATE2: (7, 9, 10, 11, 12, 21, 22, 23, 24, 25, 26, 34, 35, 39, 40, 41, 42, 43, 44),
    CREATE1: (7, 9, 10, 11, 12, 19, 21, 22, 23, 24, 25, 26, 34, 35, 39, 40, 41, 42),
}
"""Default streams. The Create 1's has no angle (20): the driver reads it every
``angle_read_period_s`` by switching to the stream plus packet 20 for one frame (with
``angle_read_period_s=0`` packet 20 is added to every frame instead)."""
STOP_CONFIRM_IDS = frozenset((39, 40, 41, 42))
"""Requested velocity / radius / right / left velocity: how the driver confirms a stop."""
ANGLE_PACKET = 20
_REQUIRED_IDS = {CREATE2: {7, 35, 43, 44} | STOP_CONFIRM_IDS,
                 CREATE1: {7, 35, 19} | STOP_CONFIRM_IDS}


def default_stream_ids(model, angle_read_period_s=1.0):
    """The default ``stream_packet_ids`` of ``model`` (see :data:`DEFAULT_STREAM_IDS`)."""
    ids = DEFAULT_STREAM_IDS[validate_model(model)]
    if model == CREATE1 and angle_read_period_s == 0:
        ids = ids[:6] + (ANGLE_PACKET,) + ids[6:]
    return ids
_MODE_CHANGE_WAIT_S = 0.02
PASSIVE_SLEEP_WARNING_S = 240.0
"""Warn after this long in Passive: a Create 2 sleeps after 5 minutes in Passive mode."""
# Radii used as the nonce of a stop sequence: Drive (0 mm/s, radius) does not move the
# robot and packet 40 reports the radius. Excluded: the spin specials -1 / +1, 0, and
# multiples of 256 (a cut Drive command completed by the flush's zeros has a radius
# low byte of 0, so no stale value can equal a nonce).
_NONCE_RADII = tuple(r for r in range(-protocol.MAX_RADIUS_MM, protocol.MAX_RADIUS_MM + 1)
                     if r & 0xFF and r not in (-1, 1))


@dataclasses.dataclass(frozen=True)
class CreateDriverConfig:
    """Validated driver parameters (units in the names)."""

    model: str = CREATE2
    deadman_timeout_s: float = 0.2
    max_speed_mps: float = 0.5
    max_wheel_speed_mm_s: int = 500
    stream_packet_ids: tuple = ()
    read_timeout_s: float = 0.02
    reconnect_period_s: float = 0.5
    feedback_timeout_s: float = 0.25
    connect_timeout_s: float = 1.0
    baud: int = 0
    wheel_base_m: float = 0.0
    wheel_variance_m: float = 1e-4
    auto_resume_safe: bool = False
    auto_resume_delay_s: float = 1.0
    angle_read_period_s: float = 1.0

    def __post_init__(self):
        validate_model(self.model)
        if not isinstance(self.auto_resume_safe, bool):
            raise HardwareConfigError(f"auto_resume_safe: must be a bool, got {self.auto_resume_safe!r}")
        for name in ("deadman_timeout_s", "max_speed_mps", "read_timeout_s", "reconnect_period_s",
                     "feedback_timeout_s", "connect_timeout_s", "wheel_base_m", "wheel_variance_m",
                     "auto_resume_delay_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise HardwareConfigError(f"{name}: must be a finite number > 0, got {value!r}")
        a = self.angle_read_period_s
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or a < 0:
            raise HardwareConfigError(f"angle_read_period_s: must be a finite number >= 0, got {a!r}")
        w = self.max_wheel_speed_mm_s
        if isinstance(w, bool) or not isinstance(w, int) or not 0 < w <= protocol.MAX_WHEEL_SPEED_MM_S:
            raise HardwareConfigError(f"max_wheel_speed_mm_s: must be an int in 1..500, got {w!r}")
        ids = self.stream_packet_ids
        table = packet_table(self.model)
        if not ids or not all(isinstance(p, int) and table.is_valid(p) for p in ids):
            raise HardwareConfigError(f"stream_packet_ids: invalid for {self.model}: {ids!r}")
        carried = set(expand_ids(ids, self.model))
        missing = _REQUIRED_IDS[self.model] - carried
        if self.model == CREATE1 and self.angle_read_period_s == 0:
            missing |= {ANGLE_PACKET} - carried
        if missing:
            raise HardwareConfigError(f"stream_packet_ids: must include packets {sorted(missing)}")
        if self.slow_angle_reads and ANGLE_PACKET in carried:
            raise HardwareConfigError(
                "stream_packet_ids: must not carry the angle (20) on a create1 with "
                "angle_read_period_s > 0 (every read resets it; the driver reads it itself)")
        try:
            protocol.stream(ids, self.model, self.baud)
            if self.slow_angle_reads:
                protocol.stream(tuple(ids) + (ANGLE_PACKET,), self.model, self.baud)
        except (HardwareConfigError, ValueError) as exc:
            raise HardwareConfigError(f"stream_packet_ids: {exc}") from None

    @property
    def slow_angle_reads(self):
        """True if the Create 1 angle is read every ``angle_read_period_s``."""
        return self.model == CREATE1 and self.angle_read_period_s > 0


@dataclasses.dataclass(frozen=True)
class BatteryStatus:
    """Battery state in SI units (as sensor_msgs/BatteryState wants them)."""

    voltage_v: float | None
    current_a: float | None
    charge_ah: float | None
    capacity_ah: float | None
    percentage: float | None
    """Charge / capacity in [0, 1]."""
    temperature_c: float | None
    charging_state: int | None


@dataclasses.dataclass(frozen=True)
class CreateStatus:
    """Snapshot of the driver state.

    ``state`` is one of ``"disconnected"``, ``"connecting"``, ``"ok"``,
    ``"passive"`` (Safe mode fell back; see ``passive_reason``), ``"no feedback"``,
    ``"confirming stop"`` (a stop sequence was sent and the stream has not shown it
    executed yet: commands are refused), ``"full"`` (someone put the robot in Full
    mode), ``"closed"``.
    """

    connected: bool
    state: str
    oi_mode: OIMode | int | None
    passive_reason: str | None
    bumps: tuple | None
    """(left, right)."""
    wheel_drops: tuple | None
    """(left, right), plus caster on a Create 1."""
    cliffs: tuple | None
    """(left, front_left, front_right, right)."""
    battery: BatteryStatus | None
    last_frame_age_s: float | None
    good_frames: int
    corrupt_frames: int
    bytes_discarded: int
    reconnect_count: int
    stream_restarts: int
    stop_confirmed: bool
    """True once the robot reported the last stop sequence executed (see module doc)."""
    stop_sequences: int
    """Stop sequences sent (connects, stream restarts, mode changes, resume_safe)."""
    last_stop_confirm_s: float | None
    """Time from sending the last confirmed stop sequence to its confirmation, s."""
    passive_for_s: float | None
    """Time since the robot fell back to Passive (None unless latched), s. A Create 2
    sleeps after 5 minutes in Passive."""
    auto_resumes: int
    """Automatic returns to Safe attempted (``auto_resume_safe``)."""
    commands_clamped: int
    commands_rejected: int
    deadman_stops: int
    wheel_command_mm_s: tuple
    """Last wheel speeds sent, (left, right) mm/s."""
    last_error: str | None


@dataclasses.dataclass(frozen=True)
class VelocityCommandResult:
    """What :meth:`CreateDriver.set_velocity` did with a command."""

    sent: bool
    clamped: bool
    left_mm_s: int
    right_mm_s: int
    reason: str | None = None


class CreateDriver:
    """Driver of one iRobot Create over an injected serial transport.

    Parameters
    ----------
    transport_factory : callable
        Zero-argument callable returning an open ``Serial``-like object; may raise
        (``OSError`` / TransportError) when the port is absent.
    model : str
        ``"create2"`` (default) or ``"create1"``.
    deadman_timeout_s : float
        Wheels are zeroed when no velocity command came for this long (s).
    max_speed_mps : float
        Limit of the forward speed (m/s).
    max_wheel_speed_mm_s : int
        Limit of each wheel's speed (mm/s, at most 500); a command exceeding it is
        scaled down keeping its curvature.
    stream_packet_ids : sequence of int, optional
        Packets to stream; default :data:`DEFAULT_STREAM_IDS` of the model.
    read_timeout_s, reconnect_period_s, feedback_timeout_s, connect_timeout_s : float
        Loop read timeout, retry period, "no feedback" threshold and the time
        allowed for the first frame after connecting (s).
    baud : int, optional
        Link baud (default: model default), used to check the stream bandwidth.
    wheel_base_m : float, optional
        Default 0.235 (Create 2) / 0.258 (Create 1).
    wheel_variance_m : float
        Odometry wheel-travel variance per metre (m^2/m).
    auto_resume_safe : bool
        After a Passive fall-back (wheel drop, cliff), go back to Safe by itself once
        no wheel drop, cliff or charger has been reported for ``auto_resume_delay_s``
        (s); off by default: someone should look at a robot that found a cliff. A
        Create 2 left in Passive sleeps after 5 minutes and no longer answers.
    angle_read_period_s : float
        Create 1 only: read the angle packet (20) once per this period instead of in
        every 15 ms frame (each read drops the fraction of a degree) and predict the
        heading in between from the requested wheel velocities
        (:class:`~dhc_hardware.create.odometry.Create1HeadingOdometry`); 0 = packet 20
        in every frame (:class:`~dhc_hardware.create.odometry.DistanceAngleOdometry`,
        loses turns slower than ~67 deg/s).
    on_sensor_state : callable, optional
        Called with each :class:`~dhc_hardware.create.packets.SensorState`, in the
        driver thread (keep it short; exceptions are logged and swallowed).
    """

    def __init__(self, transport_factory, model=CREATE2, *, deadman_timeout_s=0.2,
                 max_speed_mps=0.5, max_wheel_speed_mm_s=500, stream_packet_ids=None,
                 read_timeout_s=0.02, reconnect_period_s=0.5, feedback_timeout_s=0.25,
                 connect_timeout_s=1.0, baud=None, wheel_base_m=None, wheel_variance_m=1e-4,
                 auto_resume_safe=False, auto_resume_delay_s=1.0, angle_read_period_s=1.0,
                 on_sensor_state=None):
        if not callable(transport_factory):
            raise HardwareConfigError("transport_factory: must be a zero-argument callable")
        validate_model(model)
        self.config = CreateDriverConfig(
            model=model, deadman_timeout_s=deadman_timeout_s, max_speed_mps=max_speed_mps,
            max_wheel_speed_mm_s=max_wheel_speed_mm_s,
            stream_packet_ids=tuple(stream_packet_ids
                                    or default_stream_ids(model, angle_read_period_s)),
            read_timeout_s=read_timeout_s, reconnect_period_s=reconnect_period_s,
            feedback_timeout_s=feedback_timeout_s, connect_timeout_s=connect_timeout_s,
            baud=baud or protocol.DEFAULT_BAUD[model],
            wheel_base_m=wheel_base_m or WHEEL_BASE_M[model], wheel_variance_m=wheel_variance_m,
            auto_resume_safe=auto_resume_safe, auto_resume_delay_s=auto_resume_delay_s,
            angle_read_period_s=angle_read_period_s)
        if on_sensor_state is not None and not callable(on_sensor_state):
            raise HardwareConfigError("on_sensor_state: must be callable or None")
        self.model = model
        self._factory = transport_factory
        self.on_sensor_state = on_sensor_state
        cfg = self.config
        self._stream_cmd = protocol.stream(cfg.stream_packet_ids, model, cfg.baud)
        self._parser = StreamParser(model, cfg.stream_packet_ids)
        if cfg.slow_angle_reads:
            angle_ids = cfg.stream_packet_ids + (ANGLE_PACKET,)
            self._angle_stream_cmd = protocol.stream(angle_ids, model, cfg.baud)
            self._parser.add_expected_ids(angle_ids)
            odo_cls = Create1HeadingOdometry
        else:
            self._angle_stream_cmd = None
            odo_cls = EncoderOdometry if model == CREATE2 else DistanceAngleOdometry
        self._angle_phase = "idle"     # "requested": stream + 20 asked; "returning": back
        self._angle_request_t = 0.0
        self._last_angle_read_t = 0.0
        self._angle_read_wait_s = cfg.angle_read_period_s
        self._after_gap = False
        self._odom = odo_cls(wheel_base_m=cfg.wheel_base_m, wheel_variance_m=cfg.wheel_variance_m)
        self._lock = threading.RLock()
        self._io_lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        self._transport = None
        self._broken = False
        self._connected = False
        self._ever_connected = False
        self._closed = False
        self._confirmed = False
        self._latched = False
        self._passive_reason = None
        self._sensor = None
        self._last_frame_t = None
        self._feedback_ok = False
        self._last_restart_t = 0.0
        self._last_cmd_t = 0.0
        self._wheels = (0, 0)
        self._counts = dict(reconnect=0, restarts=0, clamped=0, rejected=0, deadman=0,
                            stop_sequences=0, auto_resumes=0)
        self._last_error = None
        self._rng = random.Random()  # nonces and read-period jitter: seeded from the OS
        self._stop_nonce = None
        self._stop_confirmed = False
        self._stop_sent_t = 0.0
        self._last_stop_confirm_s = None
        self._last_mode = None
        self._passive_since = None
        self._hazard_clear_since = None
        self._last_resume_t = 0.0
        self._sleep_warned = False

    # ------------------------------------------------------------------ lifecycle
    def start(self):
        """Start the background thread (it connects and keeps reconnecting). Returns self."""
        if self._closed:
            raise DeviceStateError("driver was closed; create a new one")
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="create-driver", daemon=True)
            self._thread.start()
        return self

    def wait_connected(self, timeout_s=2.0):
        """Block until connected (True) or ``timeout_s`` elapsed (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._connected:
                return True
            time.sleep(0.005)
        return self._connected

    def close(self):
        """Stop the thread, send zero wheel speeds then Stop (173; Create 1: pause the
        stream and Start, i.e. Passive), and close the transport. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._io_lock:
            t, self._transport = self._transport, None
            if t is not None:
                try:
                    t.write(protocol.flush() + protocol.drive_direct(right_mm_s=0, left_mm_s=0))
                    if self.model == CREATE2:
                        t.write(protocol.stop())
                    else:
                        t.write(protocol.pause_resume_stream(False) + protocol.start())
                    if hasattr(t, "flush"):
                        t.flush()
                except PORT_ERRORS as exc:
                    logger.warning("create: could not send stop on close: %s", exc)
                finally:
                    self._close_quietly(t)
        with self._lock:
            self._connected = False
            self._closed = True
            self._stop_confirmed = False
            self._wheels = (0, 0)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ public API
    #: Configuration fields :meth:`reconfigure` may change while the driver runs.
    RECONFIGURABLE = ("deadman_timeout_s", "max_speed_mps", "max_wheel_speed_mm_s", "auto_resume_safe",
                      "auto_resume_delay_s")

    def reconfigure(self, **changes):
        """Change limits while the driver runs (validated like the constructor's arguments).

        Parameters
        ----------
        **changes
            Any of :attr:`RECONFIGURABLE` (units in the names); the next command, deadman
            check and auto-resume use the new values.

        Raises
        ------
        HardwareConfigError
            An unknown field or an invalid value; nothing is changed then.
        """
        unknown = sorted(set(changes) - set(self.RECONFIGURABLE))
        if unknown:
            raise HardwareConfigError(f"{unknown}: not changeable at run time (only {self.RECONFIGURABLE})")
        self.config = dataclasses.replace(self.config, **changes)   # __post_init__ validates

    def set_velocity(self, v_mps, w_radps):
        """Command forward speed ``v_mps`` (m/s) and yaw rate ``w_radps`` (rad/s, CCW +).

        Sent as Drive Direct after clamping: ``|v| <= max_speed_mps``, then both wheel
        speeds scaled so that neither exceeds ``max_wheel_speed_mm_s``. Non-finite
        input is rejected (wheels zeroed). Returns a :class:`VelocityCommandResult`;
        it says ``sent=False`` with a reason when not connected, Passive, without
        feedback or before the robot confirmed the last stop sequence.
        """
        now = time.monotonic()
        cfg = self.config
        try:
            v, w = float(v_mps), float(w_radps)
        except (TypeError, ValueError):
            v = w = math.nan
        if not (math.isfinite(v) and math.isfinite(w)):
            with self._lock:
                self._counts["rejected"] += 1
                self._last_cmd_t = now
            sent = self._send_wheels(0, 0)
            return VelocityCommandResult(sent, False, 0, 0, "non-finite command rejected")
        clamped = False
        if abs(v) > cfg.max_speed_mps:
            v, clamped = math.copysign(cfg.max_speed_mps, v), True
        half = 0.5 * cfg.wheel_base_m
        right, left = (v + w * half) * 1e3, (v - w * half) * 1e3
        peak = max(abs(right), abs(left))
        if peak > cfg.max_wheel_speed_mm_s:
            scale = cfg.max_wheel_speed_mm_s / peak
            right, left, clamped = right * scale, left * scale, True
        right, left = int(round(right)), int(round(left))
        with self._lock:
            self._last_cmd_t = now
            if clamped:
                self._counts["clamped"] += 1
            reason = self._refusal()
        if reason is not None:
            return VelocityCommandResult(False, clamped, left, right, reason)
        sent = self._send_wheels(left, right)
        return VelocityCommandResult(sent, clamped, left, right, None if sent else "write failed")

    def resume_safe(self, timeout_s=1.0):
        """Leave a Passive fall-back: send the stop sequence with Safe (131) and wait
        until a frame shows Safe mode and the stop executed.

        Raises DeviceStateError if that does not happen within ``timeout_s`` (e.g. a
        wheel is still dropped: the robot falls back at once), or if not connected.
        """
        with self._lock:
            if not self._connected:
                raise DeviceStateError("not connected")
            self._confirmed = False
        if not self._send_mode_sequence(safe=True):
            raise DeviceStateError("could not send Safe")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._stop_confirmed:
                    return
            time.sleep(0.005)
        with self._lock:
            mode = self._sensor.oi_mode if self._sensor else None
            reason = self._passive_reason
        raise DeviceStateError(f"robot still in mode {mode!r} after Safe ({reason})")

    def odometry(self):
        """Current :class:`~dhc_hardware.create.odometry.OdometryEstimate` (odom frame)."""
        with self._lock:
            return self._odom.estimate()

    def sensor_state(self):
        """The last decoded :class:`~dhc_hardware.create.packets.SensorState` or None."""
        with self._lock:
            return self._sensor

    def status(self):
        """Return a :class:`CreateStatus` snapshot."""
        now = time.monotonic()
        with self._lock:
            s = self._sensor
            stats = self._parser.stats()
            if self._closed:
                state = "closed"
            elif not self._connected:
                state = "connecting" if self._transport is not None else "disconnected"
            elif self._latched:
                state = "passive"
            elif not self._feedback_ok:
                state = "no feedback"
            elif s is not None and s.oi_mode == OIMode.FULL:
                state = "full"
            elif not self._stop_confirmed:
                state = "confirming stop"
            else:
                state = "ok"
            bumps = drops = cliffs = battery = None
            if s is not None:
                if s.bump_left is not None:
                    bumps = (s.bump_left, s.bump_right)
                    drops = (s.wheel_drop_left, s.wheel_drop_right)
                    if self.model == CREATE1:
                        drops += (s.wheel_drop_caster,)
                if s.cliff_left is not None:
                    cliffs = (s.cliff_left, s.cliff_front_left, s.cliff_front_right, s.cliff_right)
                battery = _battery(s)
            c = self._counts
            return CreateStatus(
                connected=self._connected, state=state,
                oi_mode=None if s is None else s.oi_mode, passive_reason=self._passive_reason,
                bumps=bumps, wheel_drops=drops, cliffs=cliffs, battery=battery,
                last_frame_age_s=None if self._last_frame_t is None else now - self._last_frame_t,
                good_frames=stats.good_frames, corrupt_frames=stats.corrupt_frames,
                bytes_discarded=stats.bytes_discarded, reconnect_count=c["reconnect"],
                stream_restarts=c["restarts"], stop_confirmed=self._stop_confirmed,
                stop_sequences=c["stop_sequences"],
                last_stop_confirm_s=self._last_stop_confirm_s,
                passive_for_s=None if self._passive_since is None or not self._latched
                else now - self._passive_since,
                auto_resumes=c["auto_resumes"], commands_clamped=c["clamped"],
                commands_rejected=c["rejected"], deadman_stops=c["deadman"],
                wheel_command_mm_s=self._wheels, last_error=self._last_error)

    # ------------------------------------------------------------------ internals
    def _refusal(self):
        if not self._connected:
            return "not connected"
        if self._latched:
            return f"passive: {self._passive_reason}"
        if not self._feedback_ok:
            return "no feedback"
        if not self._stop_confirmed:
            return "stop not confirmed"
        return None

    def _send(self, data):
        with self._io_lock:
            t = self._transport
            if t is None or self._broken:
                return False
            try:
                t.write(data)
                return True
            except PORT_ERRORS as exc:
                self._broken = True
                self._set_error(f"write failed: {exc}")
                return False

    def _send_wheels(self, left, right):
        ok = self._send(protocol.drive_direct(right_mm_s=right, left_mm_s=left))
        if ok:
            with self._lock:
                self._wheels = (left, right)
        return ok

    def _set_error(self, text):
        with self._lock:
            self._last_error = text
        logger.warning("create: %s", text)

    @staticmethod
    def _close_quietly(t):
        try:
            t.close()
        except Exception as exc:  # a dying port may fail in any way while closing
            logger.debug("create: close failed: %s", exc)

    def _drop_transport(self, why):
        self._set_error(why)
        with self._io_lock:
            t, self._transport = self._transport, None
            self._broken = False
        if t is not None:
            self._close_quietly(t)
        with self._lock:
            self._connected = False
            self._feedback_ok = False
            self._confirmed = False
            self._stop_confirmed = False
            self._last_mode = None

    def _read(self, t):
        n = t.in_waiting
        return t.read(n if n > 0 else 1)

    def _run(self):
        while not self._stop.is_set():
            try:
                self._loop()
            except Exception as exc:  # never let the driver thread die: drop the port, retry
                logger.exception("create: driver loop failed")
                self._drop_transport(f"internal error: {exc!r}")
                self._stop.wait(self.config.reconnect_period_s)

    def _loop(self):
        next_attempt = 0.0
        while not self._stop.is_set():
            if self._transport is None:
                now = time.monotonic()
                if now < next_attempt:
                    self._stop.wait(min(0.02, next_attempt - now))
                    continue
                next_attempt = now + self.config.reconnect_period_s
                self._try_connect()
                continue
            if self._broken:
                self._drop_transport(self._last_error or "write failed")
                continue
            try:
                data = self._read(self._transport)
            except PORT_ERRORS as exc:
                self._drop_transport(f"read failed: {exc}")
                continue
            now = time.monotonic()
            if data:
                self._process(data, now)
            self._supervise(now)

    def _process(self, data, now):
        for values in self._parser.feed(data):
            self._handle_frame(values, now)

    def _handle_frame(self, values, now):
        state = decode_sensor_state(values, self.model, now)
        with self._lock:
            self._sensor = state
            self._last_frame_t = now
            self._feedback_ok = True
            angle_read = False
            if self.model == CREATE2:
                self._odom.update(state.left_encoder_counts, state.right_encoder_counts, now,
                                  check_plausible=self._after_gap)
                self._after_gap = False
            elif self._angle_stream_cmd is not None:
                angle_read = state.angle_deg is not None
                self._odom.update(state.distance_mm, state.requested_right_velocity_mm_s or 0,
                                  state.requested_left_velocity_mm_s or 0, state.angle_deg, now,
                                  driving=state.oi_mode in (OIMode.SAFE, OIMode.FULL))
            else:
                self._odom.update(state.distance_mm, state.angle_deg, now)
            mode = state.oi_mode
            if mode != self._last_mode and self._stop_confirmed:
                self._stop_confirmed = False  # every mode change: wheel state unknown
                logger.warning("create: OI mode %r -> %r: wheel state unknown until a stop "
                               "is confirmed", self._last_mode, mode)
            self._last_mode = mode
            # _confirmed (Safe reached after our last stop sequence) is set only by a
            # frame that shows the sequence's nonce: frames still in flight from before
            # the sequence (Safe), then the Passive of its Start, must not count as a fall-back
            if mode == OIMode.PASSIVE and self._confirmed:
                self._confirmed = False
                self._latch()
                self._passive_reason = _passive_reason(state)
                self._wheels = (0, 0)
                logger.warning("create: robot dropped to Passive (%s)", self._passive_reason)
            if (not self._stop_confirmed and self._stop_nonce is not None
                    and mode == OIMode.SAFE and state.requested_radius_mm == self._stop_nonce
                    and state.requested_velocity_mm_s == 0
                    and state.requested_right_velocity_mm_s == 0
                    and state.requested_left_velocity_mm_s == 0):
                self._stop_confirmed = True
                self._stop_nonce = None
                self._last_stop_confirm_s = now - self._stop_sent_t
                if not self._confirmed:
                    self._confirmed = True
                    if self._latched:
                        logger.info("create: back in Safe mode")
                    self._latched, self._passive_reason = False, None
        if angle_read:
            self._angle_read_done(now)
        elif self._angle_phase == "returning":
            self._angle_phase = "idle"
        callback = self.on_sensor_state
        if callback is not None:
            try:
                callback(state)
            except Exception:  # a user callback must not kill the driver thread
                logger.exception("create: on_sensor_state callback failed")

    def _supervise(self, now):
        self._auto_resume(now)
        if self._angle_stream_cmd is not None and self._connected and self._feedback_ok:
            self._schedule_angle_read(now)
        cfg = self.config
        with self._lock:
            connected = self._connected
            age = math.inf if self._last_frame_t is None else now - self._last_frame_t
            lost = connected and age > cfg.feedback_timeout_s
            if lost and self._feedback_ok:
                self._feedback_ok = False
                logger.warning("create: no feedback for %.3f s", age)
            moving = self._wheels != (0, 0)
            deadman = moving and now - self._last_cmd_t > cfg.deadman_timeout_s
            restart = lost and now - self._last_restart_t >= cfg.reconnect_period_s
            # frames arrive but show no executed stop (a mode change, or the stop was
            # lost): send the stop sequence again
            unconfirmed = (connected and not lost and not self._latched
                           and not self._stop_confirmed
                           and now - self._stop_sent_t >= cfg.reconnect_period_s)
        if moving and (deadman or lost):
            if self._send_wheels(0, 0) and deadman:
                with self._lock:
                    self._counts["deadman"] += 1
        if restart:
            with self._lock:
                self._last_restart_t = now
                self._counts["restarts"] += 1
                self._confirmed = False
            with self._lock:
                # the robot may have rebooted (counts restart) or just stalled (counts
                # continue): the first frame after the gap decides (Create 1: the angle
                # since the last read is kept either way)
                self._after_gap = True
            self._send_mode_sequence()
        elif unconfirmed:
            with self._lock:
                s = self._sensor
                # Safe was sent but the robot stays in Passive. The OI refuses Safe only
                # for a wheel drop, a cliff or a charger; Passive without one of them means
                # the Safe command has not been executed yet (a slow or lagging link whose
                # frames still predate it) or was lost: send the sequence again.
                refused = (not self._confirmed and s is not None and s.oi_mode == OIMode.PASSIVE
                           and _passive_reason(s) != "unknown")
                if refused:
                    self._latch()
                    self._passive_reason = "safe refused: " + _passive_reason(s)
            if refused:
                logger.warning("create: robot stays in Passive (%s)", self._passive_reason)
            else:
                logger.warning("create: stop not confirmed %.3f s after the stop sequence; "
                               "sending it again", now - self._stop_sent_t)
                self._send_mode_sequence()

    def _angle_read_done(self, now):
        """A frame carried the angle: switch the stream back to the list without it."""
        self._last_angle_read_t = now
        if self._angle_phase == "requested":
            self._angle_phase = "returning"
            self._angle_request_t = now
            self._send(self._stream_cmd)

    def _schedule_angle_read(self, now):
        """Create 1 slow angle reads: ask for one frame with packet 20 every period;
        re-send a Stream request that got lost."""
        cfg = self.config
        phase, since = self._angle_phase, now - self._angle_request_t
        if phase == "idle" and now - self._last_angle_read_t >= self._angle_read_wait_s:
            # reads of varying length (0.75..1.25 periods) narrow the learned gain faster
            self._angle_read_wait_s = cfg.angle_read_period_s * self._rng.uniform(0.75, 1.25)
            self._angle_phase, self._angle_request_t = "requested", now
            self._send(self._angle_stream_cmd)
        elif phase == "requested" and since >= cfg.reconnect_period_s:
            self._angle_request_t = now
            self._send(self._angle_stream_cmd)
        elif phase == "returning" and since >= cfg.reconnect_period_s:
            self._angle_request_t = now
            self._send(self._stream_cmd)

    def _relatch_odometry(self):
        """The robot may have rebooted: forget cumulative references (caller holds the lock)."""
        relatch = getattr(self._odom, "relatch", None)
        if relatch is not None:
            relatch()

    def _latch(self):
        """Enter the Passive latch (caller holds the lock)."""
        if not self._latched:
            self._passive_since = time.monotonic()
            self._sleep_warned = False
            self._hazard_clear_since = None
        self._latched = True

    def _auto_resume(self, now):
        """``auto_resume_safe``: send Safe once the hazards have been clear long enough."""
        cfg = self.config
        with self._lock:
            if not self._latched or not self._connected or not self._feedback_ok:
                return
            s = self._sensor
            passive_for = now - (self._passive_since or now)
            if passive_for > PASSIVE_SLEEP_WARNING_S and not self._sleep_warned:
                self._sleep_warned = True
                logger.warning("create: in Passive for %.0f s: a Create 2 sleeps after 5 minutes "
                               "in Passive (wake it with the Clean button)", passive_for)
            if not cfg.auto_resume_safe or s is None:
                return
            clear = not (s.any_wheel_drop or s.any_cliff or s.charging_sources)
            if not clear:
                self._hazard_clear_since = None
                return
            if self._hazard_clear_since is None:
                self._hazard_clear_since = now
            due = (now - self._hazard_clear_since >= cfg.auto_resume_delay_s
                   and now - self._last_resume_t >= cfg.reconnect_period_s)
            if due:
                self._last_resume_t = now
                self._counts["auto_resumes"] += 1
                reason = self._passive_reason
        if due:
            logger.warning("create: %s cleared for %.1f s: returning to Safe (auto_resume_safe)",
                           reason, cfg.auto_resume_delay_s)
            self._send_mode_sequence(safe=True)

    def _new_nonce(self):
        last = self._sensor.requested_radius_mm if self._sensor is not None else None
        while True:
            nonce = self._rng.choice(_NONCE_RADII)
            if nonce != last and nonce != self._stop_nonce:
                return nonce

    def _send_mode_sequence(self, safe=None):
        """Flush, Start, Safe (unless latched in Passive, or ``safe`` False), a stop
        tagged with a fresh nonce radius, Stream. The wheel state is unknown until
        :meth:`_handle_frame` sees the nonce executed."""
        with self._lock:
            with_safe = (not self._latched) if safe is None else safe
            nonce = self._new_nonce()
            self._stop_nonce = nonce
            self._stop_confirmed = False
            self._confirmed = False  # Start passes through Passive: not a Safe fall-back
            self._stop_sent_t = time.monotonic()
            self._counts["stop_sequences"] += 1
        ok = True
        stream_cmd = self._stream_cmd
        if self._angle_stream_cmd is not None:  # the first frames (re)set the angle reference
            stream_cmd = self._angle_stream_cmd
            self._angle_phase, self._angle_request_t = "requested", time.monotonic()
        for chunk in stop_sequence(stream_cmd, nonce, with_safe):
            ok = ok and self._send(chunk)
            if chunk[-1] in (protocol.Opcode.START, protocol.Opcode.SAFE):
                # let the chunk go out on the line (10 bits a byte), then the mode settle
                time.sleep(_MODE_CHANGE_WAIT_S + 10.0 * len(chunk) / self.config.baud)
        return ok

    def _try_connect(self):
        cfg = self.config
        try:
            t = self._factory()
        except Exception as exc:  # the factory is user code: any failure means "no port yet"
            self._set_error(f"transport_factory failed: {exc}")
            return
        try:
            if hasattr(t, "timeout"):
                t.timeout = cfg.read_timeout_s
            t.reset_input_buffer()
            self._parser.reset()
            with self._io_lock:
                self._transport, self._broken = t, False
            probe_base = self._parser.good_frames
            was_streaming = self._pump(3 * protocol.STREAM_PERIOD_S + cfg.read_timeout_s,
                                       lambda: self._parser.good_frames > probe_base)
            if not was_streaming:
                with self._lock:
                    self._relatch_odometry()
            with self._lock:
                self._confirmed = False
                frames_before = self._parser.good_frames
            if not self._send_mode_sequence():
                raise OSError(self._last_error or "write failed")
            with self._lock:
                latched = self._latched
            if latched:
                ok = self._pump(cfg.connect_timeout_s,
                                lambda: self._parser.good_frames > frames_before + 1)
            else:
                ok = self._pump(cfg.connect_timeout_s, lambda: self._stop_confirmed)
                if not ok and self._parser.good_frames > frames_before:
                    with self._lock:
                        s = self._sensor
                        if s is not None and s.oi_mode == OIMode.PASSIVE \
                                and _passive_reason(s) != "unknown":  # Safe refused (see _supervise)
                            self._latch()
                            self._passive_reason = "safe refused: " + _passive_reason(s)
                    # else: Safe but the stop not (yet) seen executed: connected, commands
                    # refused, the supervisor re-sends the stop sequence
                    ok = True
        except PORT_ERRORS as exc:
            self._drop_transport(f"connect failed: {exc}")
            return
        if not ok:
            self._drop_transport("no stream frame after connecting")
            return
        with self._lock:
            self._connected = True
            self._feedback_ok = True
            self._wheels = (0, 0)  # the last wheel command sent was the stop sequence
            self._last_restart_t = time.monotonic()
            if self._ever_connected:
                self._counts["reconnect"] += 1
            self._ever_connected = True
            self._last_error = None
        logger.info("create: connected (%s)", "continuing odometry" if was_streaming
                    else "odometry re-latched")

    def _pump(self, duration_s, done):
        """Read and process frames for up to ``duration_s`` until ``done()``; raises OSError."""
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline and not self._stop.is_set():
            data = self._read(self._transport)
            if data:
                self._process(data, time.monotonic())
            if self._broken:
                raise OSError(self._last_error or "write failed")
            if done():
                return True
        return bool(done())


def stop_sequence(stream_cmd, nonce_radius_mm, safe=True):
    """The byte chunks of the driver's (re)connect / stop sequence, in sending order.

    Parameters
    ----------
    stream_cmd : bytes
        The Stream (148) request to end with.
    nonce_radius_mm : int
        Radius of the tagging Drive (0 mm/s, radius) command, see the module doc.
    safe : bool
        Include Safe (131); False while latched in Passive.

    Returns
    -------
    list of bytes
        ``[flush + Start, Safe, Drive Direct(0, 0) + Drive(0, nonce) + Stream]``
        (without the Safe chunk if ``safe`` is False).
    """
    chunks = [protocol.flush() + protocol.start()]
    if safe:
        chunks.append(protocol.safe())
    chunks.append(protocol.drive_direct(right_mm_s=0, left_mm_s=0)
                  + protocol.drive(0, nonce_radius_mm) + stream_cmd)
    return chunks


def _passive_reason(state):
    if state.any_wheel_drop:
        return "wheel drop"
    if state.any_cliff:
        return "cliff"
    if state.charging_sources:
        return "charger"
    return "unknown"


def _battery(s):
    def scale(value, k):
        return None if value is None else value * k

    pct = None
    if s.charge_mah is not None and s.capacity_mah:
        pct = max(0.0, min(1.0, s.charge_mah / s.capacity_mah))
    return BatteryStatus(voltage_v=scale(s.voltage_mv, 1e-3), current_a=scale(s.current_ma, 1e-3),
                         charge_ah=scale(s.charge_mah, 1e-3), capacity_ah=scale(s.capacity_mah, 1e-3),
                         percentage=pct,
                         temperature_c=None if s.temperature_c is None else float(s.temperature_c),
                         charging_state=s.charging_state)
