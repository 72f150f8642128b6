"""Pan servo driver: Dynamixel X-series in extended position mode over an injected transport.

The transport is any pyserial-``Serial``-like object (``read(n)``, ``write(b)``,
``reset_input_buffer()``, ``close()``) with a finite read timeout: a real port from
:func:`dhc_hardware.servo.transport.serial_transport`, or a pty of the simulator
opened the same way. Every request is one instruction / status exchange; a reply
that does not arrive within ``timeout_s`` or arrives corrupted is retried
``retries`` more times.

Matching replies to requests: Protocol 2.0 status packets do not say which request
they answer, and a reply that missed its timeout still arrives later. Before every
attempt the input buffer is discarded; a reply whose data size differs from the
request's is stale and skipped; and after any timeout (a reply may still be in
flight) the next transaction is preceded by a *resync*: a read of the control table
from address 0 with a length no other request uses (71..102, a new one each time),
and every status packet before its reply is discarded. The line keeps its order, so
once the resync's reply is in, nothing older can follow.
"""
import dataclasses
import logging
import math
import threading
import time

from dhc_hardware.errors import (PORT_ERRORS, DeviceStateError, DeviceTimeoutError, HardwareConfigError,
                                 HardwareError, ProtocolError, TransportError)
from dhc_hardware.servo import control_table as ct
from dhc_hardware.servo import protocol as p

logger = logging.getLogger(__name__)


class ServoStatusError(DeviceStateError):
    """The servo answered, but refused the instruction (non-zero error number).

    Attributes
    ----------
    error : int
        Raw status error byte.
    info : dhc_hardware.servo.protocol.ErrorInfo
        Decoded error (alert bit, error number, description).
    """

    def __init__(self, message, error):
        self.error = error
        self.info = p.decode_error(error)
        super().__init__(f"{message}: {self.info.description} (error byte 0x{error:02X})")


@dataclasses.dataclass(frozen=True)
class PingInfo:
    """Answer to a ping: ``model_number`` (1020 = XM430-W350) and ``firmware_version``."""

    model_number: int
    firmware_version: int


@dataclasses.dataclass(frozen=True)
class DriverStatus:
    """Communication health counters since the driver was created.

    Attributes
    ----------
    transactions : int
        Instruction / status exchanges completed successfully.
    timeouts : int
        Attempts that got no reply within ``timeout_s``.
    crc_errors : int
        Attempts whose reply was corrupted (bad CRC, bad length, wrong size).
    device_crc_errors : int
        Attempts the servo answered with its CRC error (our packet was damaged).
    retries : int
        Attempts beyond the first of each request.
    last_error_number : int
        Error number of the last status packet (0 = processed).
    last_hardware_error : int
        Last value read from Hardware Error Status (70); 0 = none.
    alert : bool
        Alert bit of the last status packet.
    stale_replies, resyncs : int
        See the attributes' docs.
    """

    transactions: int = 0
    timeouts: int = 0
    stale_replies: int = 0
    """Status packets discarded as answers to earlier requests."""
    resyncs: int = 0
    """Resync reads after a timeout (see the module doc)."""
    crc_errors: int = 0
    device_crc_errors: int = 0
    retries: int = 0
    last_error_number: int = 0
    last_hardware_error: int = 0
    alert: bool = False


@dataclasses.dataclass(frozen=True)
class HealthInfo:
    """Torque Enable (64), Status Return Level (68) and Hardware Error Status (70)."""

    torque_enabled: bool
    status_return_level: int
    hardware_error: int


@dataclasses.dataclass(frozen=True)
class EepromCheck:
    """What :meth:`PanServoDriver.configure` found in the EEPROM and changed.

    Attributes
    ----------
    drive_mode, homing_offset_counts, operating_mode : int
        Values read.
    changes : tuple of str
        Human-readable ``"item: old -> new"`` for every EEPROM write made.
    """

    drive_mode: int
    homing_offset_counts: int
    operating_mode: int
    changes: tuple = ()


EEPROM_POLICIES = ("normalise", "refuse")
RESYNC_LENGTHS = tuple(range(71, 103))
"""Read lengths only resyncs use (address 0: model number .. hardware error status)."""
_BAD_DRIVE_MODE_BITS = ct.DRIVE_MODE_REVERSE | ct.DRIVE_MODE_TIME_BASED
_TICK_MODULO = 32768
_TICK_TOLERANCE_MS = 100.0


@dataclasses.dataclass(frozen=True)
class MotionState:
    """Moving (122), Present Velocity (128) and Present Position (132) read in one request.

    Attributes
    ----------
    position_rad : float
        Pan angle, rad.
    velocity_rad_s : float
        Pan rate, rad/s.
    moving : bool
        A profile is in progress or the speed exceeds Moving Threshold.
    tick_ms : int or None
        Realtime Tick (120), ms modulo 32768; restarts at every power-up.
    tick_jump : bool
        The tick did not advance with the host clock since the previous read (a
        reboot or brown-out is likely: check the torque).
    """

    position_rad: float
    velocity_rad_s: float
    moving: bool
    tick_ms: int | None = None
    tick_jump: bool = False


def _describe_eeprom(drive_mode, homing_offset):
    parts = [f"Drive Mode 0x{drive_mode:02X}"]
    if drive_mode & ct.DRIVE_MODE_REVERSE:
        parts.append("reverse direction: the pan would be mirrored")
    if drive_mode & ct.DRIVE_MODE_TIME_BASED:
        parts.append("time-based profile: Profile Velocity would be a duration")
    parts.append(f"Homing Offset {homing_offset} counts")
    return ", ".join(parts)


class PanServoDriver:
    """Drive the stereo rig's pan servo.

    Parameters
    ----------
    transport : serial.Serial-like
        Open transport (not owned until :meth:`close`).
    servo_id : int
        Dynamixel id, 0..252 (factory 1).
    timeout_s : float
        Time allowed for each reply, s.
    retries : int
        Extra attempts after a timeout or a corrupted reply (total ``1 + retries``).
    min_angle_rad, max_angle_rad : float
        Accepted goal range, rad (default +-pi).
    zero_offset_counts : int
        Present-position count of pan angle 0 (see :mod:`.control_table`).
    eeprom_policy : str
        What :meth:`configure` does when Drive Mode (10) has the reverse or the
        time-based-profile bit set, or Homing Offset (20) is not 0 (left by the
        vendor's tool: the pan would be mirrored, the speed limit a duration, the zero
        shifted): ``"normalise"`` (default) clears / zeroes them (an EEPROM write,
        logged), ``"refuse"`` raises :class:`~dhc_hardware.errors.HardwareConfigError`.
    clock : callable
        Monotonic clock (s) for the Realtime Tick check.
    """

    def __init__(self, transport, servo_id=1, timeout_s=0.05, retries=3, min_angle_rad=-math.pi,
                 max_angle_rad=math.pi, zero_offset_counts=ct.DEFAULT_ZERO_OFFSET_COUNTS,
                 eeprom_policy="normalise", clock=time.monotonic):
        if not (isinstance(servo_id, int) and 0 <= servo_id <= p.MAX_DEVICE_ID):
            raise HardwareConfigError(f"servo_id={servo_id!r} not an int in 0..252")
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise HardwareConfigError(f"timeout_s={timeout_s} must be finite and > 0")
        if not (isinstance(retries, int) and retries >= 0):
            raise HardwareConfigError(f"retries={retries!r} must be an int >= 0")
        if not (math.isfinite(min_angle_rad) and math.isfinite(max_angle_rad)
                and min_angle_rad < max_angle_rad):
            raise HardwareConfigError(
                f"min_angle_rad={min_angle_rad}, max_angle_rad={max_angle_rad}: need finite min < max")
        if not isinstance(zero_offset_counts, int):
            raise HardwareConfigError(f"zero_offset_counts={zero_offset_counts!r} must be an int")
        if eeprom_policy not in EEPROM_POLICIES:
            raise HardwareConfigError(f"eeprom_policy={eeprom_policy!r} not one of {EEPROM_POLICIES}")
        for name, angle in (("min_angle_rad", min_angle_rad), ("max_angle_rad", max_angle_rad)):
            if abs(ct.radians_to_counts(angle, zero_offset_counts)) > ct.EXTENDED_POSITION_LIMIT:
                raise HardwareConfigError(f"{name}={angle} outside the extended position range")
        if getattr(transport, "timeout", 0) is None:
            raise HardwareConfigError("transport.timeout is None (blocking reads); set a finite timeout")
        self._transport = transport
        self._id = servo_id
        self._timeout_s = float(timeout_s)
        self._retries = retries
        self._min = float(min_angle_rad)
        self._max = float(max_angle_rad)
        self._zero = zero_offset_counts
        self._parser = p.StatusParser()
        self._lock = threading.RLock()
        self._status = DriverStatus()
        self._goal = None
        self._check_alert = True
        self._policy = eeprom_policy
        self._clock = clock
        self._outstanding = False  # a reply to an earlier request may still be in flight
        self._resync_index = 0
        self._tick_ref = None     # (tick ms, host time s) of the last motion read
        self.eeprom = None        # EepromCheck of the last configure()
        self.configured_profile_velocity = None

    # ------------------------------------------------------------------ transactions
    def _count(self, **changes):
        self._status = dataclasses.replace(self._status, **changes)

    def _await_status(self, deadline, expect_params=None):
        """Read until a status packet from our id that can answer the request (an error
        reply, or ``expect_params`` data bytes); ProtocolError if a corrupt one came.
        Replies of another size are stale answers to earlier requests: skipped."""
        corrupt = None
        while True:
            try:
                packet = self._parser.next_packet()
            except p.ProtocolError as exc:
                corrupt = exc
                continue
            if packet is not None:
                if packet.packet_id != self._id:
                    logger.debug("ignoring status from id %d", packet.packet_id)
                    continue
                if expect_params is not None and packet.error_number == 0 \
                        and len(packet.params) != expect_params:
                    self._count(stale_replies=self._status.stale_replies + 1)
                    self._outstanding = True  # more may follow: resync before the next one
                    logger.debug("stale status (%d data bytes, expected %d) skipped",
                                 len(packet.params), expect_params)
                    continue
                return packet
            if corrupt is not None:
                raise corrupt
            if time.monotonic() >= deadline:
                return None
            try:
                data = self._transport.read(self._parser.bytes_wanted())
            except PORT_ERRORS as exc:
                raise TransportError(f"servo transport read failed: {exc}") from exc
            if data:
                self._parser.feed(data)
            else:
                time.sleep(0.0005)  # a transport with timeout=0 must not spin the CPU

    def _transact(self, packet, what, expect_params=None):
        """Send ``packet``, return the StatusPacket; retries on timeout / corruption.

        ``expect_params`` (data bytes of a successful reply) also rejects a late reply
        to an earlier, timed-out request that slips into this attempt.
        """
        with self._lock:
            failure = None
            for attempt in range(1 + self._retries):
                if attempt:
                    self._count(retries=self._status.retries + 1)
                if self._outstanding and not self._resync():
                    failure = None  # counted as this attempt's timeout
                    continue
                try:
                    self._transport.reset_input_buffer()
                    self._parser.reset()
                    self._transport.write(packet)
                except PORT_ERRORS as exc:
                    raise TransportError(f"servo transport write failed: {exc}") from exc
                deadline = time.monotonic() + self._timeout_s
                try:
                    status = self._await_status(deadline, expect_params)
                except p.ProtocolError as exc:
                    self._count(crc_errors=self._status.crc_errors + 1)
                    failure = exc
                    logger.warning("%s: corrupted reply (attempt %d): %s", what, attempt + 1, exc)
                    continue
                if status is None:
                    self._count(timeouts=self._status.timeouts + 1)
                    self._outstanding = True  # its reply may still come
                    failure = None
                    logger.warning("%s: no reply within %.3f s (attempt %d)", what,
                                   self._timeout_s, attempt + 1)
                    continue
                if status.error_number == p.ErrorNumber.CRC:
                    self._count(device_crc_errors=self._status.device_crc_errors + 1)
                    failure = p.ProtocolError(f"{what}: the servo received a damaged packet")
                    continue
                self._count(transactions=self._status.transactions + 1,
                            last_error_number=status.error_number, alert=status.alert)
                if status.alert and self._check_alert:
                    self._refresh_hardware_error()
                if status.error_number:
                    raise ServoStatusError(f"servo {self._id} refused {what}", status.error)
                return status
            attempts = 1 + self._retries
            if failure is not None:
                raise ProtocolError(f"{what}: corrupted replies after {attempts} attempts: {failure}")
            raise DeviceTimeoutError(
                f"{what}: servo {self._id} did not answer in {self._timeout_s} s, {attempts} attempts")

    def _resync(self):
        """One resync read (module doc): True once no reply to an earlier request can
        still be on its way; False if it was not answered (the attempt is lost)."""
        length = RESYNC_LENGTHS[self._resync_index % len(RESYNC_LENGTHS)]
        self._resync_index += 1
        self._count(resyncs=self._status.resyncs + 1)
        try:
            self._transport.reset_input_buffer()
            self._parser.reset()
            self._transport.write(p.build_read(self._id, 0, length))
        except PORT_ERRORS as exc:
            raise TransportError(f"servo transport write failed: {exc}") from exc
        deadline = time.monotonic() + self._timeout_s
        while True:
            try:
                status = self._await_status(deadline, expect_params=length)
            except p.ProtocolError:
                self._count(crc_errors=self._status.crc_errors + 1)
                continue  # a damaged packet: keep listening until the deadline
            break
        if status is None:
            self._count(timeouts=self._status.timeouts + 1)
            return False
        if status.error_number == p.ErrorNumber.CRC:
            self._count(device_crc_errors=self._status.device_crc_errors + 1)
            return False
        self._outstanding = False  # an answer to this very read: the line is clean
        return True

    def _refresh_hardware_error(self):
        self._check_alert = False  # the read below carries the alert bit too
        try:
            value = self.hardware_error()
            logger.error("servo %d hardware error status 0x%02X", self._id, value)
        except HardwareError as exc:  # the request itself succeeded: report, do not raise
            logger.error("servo %d alert bit set, hardware error status unreadable: %s", self._id, exc)
        finally:
            self._check_alert = True

    # ------------------------------------------------------------------ raw access
    def read(self, address, size):
        """Read ``size`` bytes of the control table at ``address``.

        Returns
        -------
        bytes
            Exactly ``size`` bytes, little-endian as stored.

        Raises
        ------
        DeviceTimeoutError, ProtocolError, ServoStatusError, TransportError
        """
        packet = p.build_read(self._id, address, size)
        return self._transact(packet, f"read {size}@{address}", expect_params=size).params

    def write(self, address, data):
        """Write ``data`` (bytes, little-endian) at control-table ``address``.

        Raises
        ------
        DeviceTimeoutError, ProtocolError, ServoStatusError, TransportError
        """
        try:
            data = bytes(data)
        except TypeError as exc:
            raise HardwareConfigError(f"write data must be bytes-like, got {type(data).__name__}") from exc
        self._transact(p.build_write(self._id, address, data), f"write {len(data)}@{address}",
                       expect_params=0)

    def read_item(self, item):
        """Read a :class:`~.control_table.ControlItem`; returns its integer value."""
        return item.decode(self.read(item.address, item.size))

    def write_item(self, item, value):
        """Write an integer value to a :class:`~.control_table.ControlItem`."""
        if not item.minimum <= value <= item.maximum:
            raise HardwareConfigError(f"{item.name}={value} outside {item.minimum}..{item.maximum}")
        self.write(item.address, item.encode(value))

    # ------------------------------------------------------------------ servo API
    def ping(self):
        """Ping the servo. Returns :class:`PingInfo`."""
        status = self._transact(p.build_ping(self._id), "ping", expect_params=3)
        return PingInfo(status.params[0] | status.params[1] << 8, status.params[2])

    def configure(self, profile_velocity_rad_s=None):
        """Ping, check the EEPROM, extended position mode (4), profile, torque on.

        The EEPROM block 10..23 is read in one request: Operating Mode (11) must be 4;
        Drive Mode (10) must have the reverse (bit 0) and time-based-profile (bit 2)
        bits clear and Homing Offset (20) must be 0, else ``eeprom_policy`` applies
        (normalise: written, logged; refuse: HardwareConfigError naming the values).
        The torque is switched off only when an EEPROM write is needed (the EEPROM is
        locked while it is on), so re-configuring a running servo does not let go of
        the rig. The result is in :attr:`eeprom`.

        Parameters
        ----------
        profile_velocity_rad_s : float, optional
            Speed limit of the motion profile, rad/s (0 = the servo's maximum).
            Written after the mode (a mode change resets it to 0). Kept for
            :meth:`reapply`.

        Returns
        -------
        PingInfo
        """
        info = self.ping()
        start = ct.DRIVE_MODE.address
        block = self.read(start, ct.HOMING_OFFSET.address + ct.HOMING_OFFSET.size - start)

        def value(item):
            return item.decode(block[item.address - start:item.address - start + item.size])

        drive, mode, offset = value(ct.DRIVE_MODE), value(ct.OPERATING_MODE), value(ct.HOMING_OFFSET)
        writes = []
        if drive & _BAD_DRIVE_MODE_BITS:
            writes.append((ct.DRIVE_MODE, drive, drive & ~_BAD_DRIVE_MODE_BITS))
        if offset != 0:
            writes.append((ct.HOMING_OFFSET, offset, 0))
        if writes and self._policy == "refuse":
            raise HardwareConfigError(
                f"servo {self._id} EEPROM differs from what dhc expects: "
                f"{_describe_eeprom(drive, offset)}; clear Drive Mode bits 0 (reverse) and 2 "
                f"(time-based profile) and set Homing Offset to 0 with DYNAMIXEL Wizard, or "
                f"use eeprom_policy='normalise'")
        if mode != ct.MODE_EXTENDED_POSITION:
            writes.append((ct.OPERATING_MODE, mode, ct.MODE_EXTENDED_POSITION))
        if writes:
            self.set_torque(False)  # EEPROM writes need the torque off
            for item, old, new in writes:
                self.write_item(item, new)
                if item is not ct.OPERATING_MODE:
                    logger.warning("servo %d: %s %d -> %d (%s; eeprom_policy=normalise)",
                                   self._id, item.name, old, new, _describe_eeprom(drive, offset))
        self.eeprom = EepromCheck(drive, offset, mode,
                                  tuple(f"{it.name}: {old} -> {new}" for it, old, new in writes))
        if profile_velocity_rad_s is not None:
            self.set_profile_velocity(profile_velocity_rad_s)
        self.configured_profile_velocity = profile_velocity_rad_s
        self.set_torque(True)
        logger.info("servo %d (model %d, fw %d) configured: extended position mode",
                    self._id, info.model_number, info.firmware_version)
        return info

    def reapply(self):
        """Configure again (same profile velocity) and re-send the last goal: after a
        reboot, a brown-out or a reconnect. Returns :class:`PingInfo`."""
        goal = self._goal
        info = self.configure(self.configured_profile_velocity)
        if goal is not None:
            self.set_goal(goal)
        return info

    def check_health(self):
        """Read Torque Enable, Status Return Level and Hardware Error Status (one read).

        A servo that was configured and now reports the torque off without a hardware
        error has rebooted (brown-out): RAM is back to its defaults and goals are
        ignored until :meth:`reapply`. Returns :class:`HealthInfo`.
        """
        start = ct.TORQUE_ENABLE.address
        block = self.read(start, ct.HARDWARE_ERROR_STATUS.address + 1 - start)
        info = HealthInfo(bool(block[0]), block[ct.STATUS_RETURN_LEVEL.address - start],
                          block[ct.HARDWARE_ERROR_STATUS.address - start])
        self._count(last_hardware_error=info.hardware_error)
        return info

    def set_torque(self, enabled):
        """Turn the motor torque on (holds position) or off (free-running)."""
        self.write_item(ct.TORQUE_ENABLE, 1 if enabled else 0)

    def torque_enabled(self):
        """bool: Torque Enable (64)."""
        return bool(self.read_item(ct.TORQUE_ENABLE))

    def set_profile_velocity(self, speed_rad_s):
        """Set Profile Velocity (112) from a speed in rad/s (0 = maximum speed)."""
        if not (math.isfinite(speed_rad_s) and speed_rad_s >= 0):
            raise HardwareConfigError(f"profile_velocity_rad_s={speed_rad_s} must be finite and >= 0")
        units = ct.rad_s_to_velocity_units(speed_rad_s)
        if speed_rad_s > 0:
            units = max(units, 1)
        self.write_item(ct.PROFILE_VELOCITY, units)

    def set_goal(self, angle_rad):
        """Command the pan angle.

        Parameters
        ----------
        angle_rad : float
            Goal, rad, within [min_angle_rad, max_angle_rad].

        Raises
        ------
        HardwareConfigError
            NaN, infinite or out-of-range goal (nothing is sent).
        """
        angle_rad = self.validate_goal(angle_rad)
        self.write_item(ct.GOAL_POSITION, ct.radians_to_counts(angle_rad, self._zero))
        self._goal = angle_rad

    def validate_goal(self, angle_rad):
        """The goal as a float (rad), or HardwareConfigError if NaN, infinite or out of
        [min_angle_rad, max_angle_rad]. Talks to no servo."""
        try:
            angle_rad = float(angle_rad)
        except (TypeError, ValueError) as exc:
            raise HardwareConfigError(f"goal angle_rad={angle_rad!r} is not a number") from exc
        if not math.isfinite(angle_rad):
            raise HardwareConfigError(f"goal angle_rad={angle_rad} is not finite")
        if not self._min <= angle_rad <= self._max:
            raise HardwareConfigError(
                f"goal angle_rad={angle_rad:.6f} outside [{self._min:.6f}, {self._max:.6f}]")
        return angle_rad

    def goal(self):
        """float or None: last goal sent by :meth:`set_goal`, rad."""
        return self._goal

    def present_position(self):
        """float: Present Position (132) as a pan angle, rad."""
        return ct.counts_to_radians(self.read_item(ct.PRESENT_POSITION), self._zero)

    def present_velocity(self):
        """float: Present Velocity (128), rad/s."""
        return ct.velocity_units_to_rad_s(self.read_item(ct.PRESENT_VELOCITY))

    def is_moving(self):
        """bool: Moving (122): a profile is in progress or the speed exceeds the threshold."""
        return bool(self.read_item(ct.MOVING))

    def motion_state(self):
        """MotionState: Realtime Tick, moving flag, velocity and position in one 16-byte
        read at 120. ``tick_jump`` is set when the tick did not advance like the host
        clock since the previous call (more than 100 ms or 5 % apart): the servo has
        probably restarted."""
        start = ct.REALTIME_TICK.address
        block = self.read(start, ct.PRESENT_POSITION.address + ct.PRESENT_POSITION.size - start)
        now = self._clock()

        def item(it):
            return it.decode(block[it.address - start:it.address - start + it.size])

        tick = item(ct.REALTIME_TICK)
        jump = False
        if self._tick_ref is not None:
            elapsed_ms = (now - self._tick_ref[1]) * 1e3
            expected = (self._tick_ref[0] + elapsed_ms) % _TICK_MODULO
            diff = (tick - expected + _TICK_MODULO / 2) % _TICK_MODULO - _TICK_MODULO / 2
            jump = abs(diff) > max(_TICK_TOLERANCE_MS, 0.05 * elapsed_ms)
        self._tick_ref = (tick, now)
        return MotionState(ct.counts_to_radians(item(ct.PRESENT_POSITION), self._zero),
                           ct.velocity_units_to_rad_s(item(ct.PRESENT_VELOCITY)), bool(item(ct.MOVING)),
                           tick, jump)

    def wait_until_reached(self, tolerance_rad=ct.RAD_PER_COUNT, timeout_s=5.0, poll_interval_s=0.01):
        """Poll until the servo has stopped within ``tolerance_rad`` of the last goal.

        "Reached" means Moving (122) is 0 (the profile has finished) and
        |present position - goal| <= ``tolerance_rad``.

        Parameters
        ----------
        tolerance_rad : float
            Accepted |present - goal|, rad (default 1 count, 1.53e-3 rad).
        timeout_s : float
            Give up after this long, s.
        poll_interval_s : float
            Pause between reads, s.

        Returns
        -------
        float
            The present position reached, rad.

        Raises
        ------
        DeviceStateError
            No goal was set.
        DeviceTimeoutError
            Not reached in time.
        """
        if self._goal is None:
            raise DeviceStateError("wait_until_reached: no goal has been set")
        deadline = time.monotonic() + timeout_s
        while True:
            state = self.motion_state()
            if not state.moving and abs(state.position_rad - self._goal) <= tolerance_rad:
                return state.position_rad
            if time.monotonic() >= deadline:
                raise DeviceTimeoutError(f"pan goal {self._goal:.4f} rad not reached in {timeout_s} s "
                                         f"(at {state.position_rad:.4f}, moving={state.moving})")
            time.sleep(poll_interval_s)

    def hardware_error(self):
        """int: Hardware Error Status (70) bits, also stored in :meth:`status`."""
        value = self.read_item(ct.HARDWARE_ERROR_STATUS)
        self._count(last_hardware_error=value)
        return value

    def reboot(self):
        """Send the reboot instruction (clears a hardware-error shutdown; torque is off after).

        A real servo takes a moment to boot: ping it before further requests.
        """
        self._check_alert = False  # the servo is restarting: do not query it now
        try:
            self._transact(p.build_reboot(self._id), "reboot", expect_params=0)
        finally:
            self._check_alert = True
        self._goal = None
        self._tick_ref = None  # the tick restarts
        self._count(last_hardware_error=0, alert=False)

    @property
    def transport(self):
        """The transport given to the constructor."""
        return self._transport

    def status(self):
        """DriverStatus: snapshot of the communication counters."""
        return self._status

    def close(self):
        """Close the transport."""
        self._transport.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
