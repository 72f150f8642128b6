"""A Dynamixel X-series (XM430-W350) simulator speaking Protocol 2.0 on a pty.

The simulator owns the master side of a pseudo-terminal; clients (the real
:class:`~dhc_hardware.servo.driver.PanServoDriver` over pyserial, or the ROBOTIS
``dynamixel_sdk``) open the slave side by path, exactly as they would open
``/dev/serial/by-id/usb-FTDI_..._U2D2...``. ``link_path`` gives that path a stable
name (a symlink), like udev does for the real adapter.

Modelled: the control-table memory (EEPROM area writable only with torque off),
the instruction set ping / read / write / reboot / sync read / sync write, status
return level, error numbers, the alert bit with Hardware Error Status, and a rate
limited motion model (constant speed = min(Profile Velocity, Velocity Limit,
``max_speed_rad_s``); Profile Velocity 0 means the maximum speed). Drive Mode (10):
reverse mode (bit 0: positions, goals and velocities mirrored) and the time-based
profile (bit 2: Profile Velocity is the move's duration in ms). Realtime Tick (120)
restarts at every power-up. Faults a lab sees: :meth:`~ServoSimulator.brown_out`
(power dip: RAM back to defaults, torque off, silent while booting), late replies
(:meth:`~ServoSimulator.set_late_replies`, kept in order like a USB adapter's
queue), :meth:`~ServoSimulator.unplug` / :meth:`~ServoSimulator.replug` of the
adapter (the servo keeps its state), EEPROM set by the vendor's tool
(:meth:`~ServoSimulator.set_register`), and an FTDI latency timer
(``ftdi_sysfs_root``). Not modelled:
baud rate and Return Delay Time (a pty has no line rate; replies are immediate),
Profile Acceleration (stored, motion is rectangular), indirect addresses, reg
write / action / bulk / factory reset / clear (answered with an Instruction Error).

Bad CRC: the e-Manual defines error number 0x03 "CRC Error: CRC of the sent Packet
does not match" in the status packet, so by default a complete instruction packet
addressed to this servo with a bad CRC is not executed and is answered with a status
packet carrying error 0x03 and no data (``reply_on_bad_crc=False``: stay silent).
"""
import collections
import dataclasses
import logging
import math
import os
import random
import select
import threading
import time
import tty

from dhc_hardware.errors import HardwareConfigError, TransportError
from dhc_hardware.servo import control_table as ct
from dhc_hardware.servo import protocol as p

logger = logging.getLogger(__name__)

_VALID_MODES = (ct.MODE_CURRENT, ct.MODE_VELOCITY, ct.MODE_POSITION, ct.MODE_EXTENDED_POSITION,
                ct.MODE_CURRENT_BASED_POSITION, ct.MODE_PWM)


@dataclasses.dataclass(frozen=True)
class SimulatorCounters:
    """Snapshot of what the simulator saw and did (all counts since start)."""

    packets_received: int
    bad_crc_received: int
    replies_sent: int
    replies_dropped: int
    replies_corrupted: int
    replies_late: int = 0
    power_ups: int = 0
    """Reboots (instruction) and brown-outs since start."""
    plug_count: int = 0
    latency_ms: int = 0
    """Reply delay of the emulated FTDI latency timer last applied (0 without one)."""


class ServoSimulator:
    """Simulated pan servo on a pty, run by a background thread.

    Parameters
    ----------
    link_path : str or os.PathLike, optional
        Symlink created to the pty slave (replaced if it is already a symlink).
        Without it, clients use :attr:`port` (the ``/dev/pts/N`` path).
    servo_id : int
        Dynamixel id, 0..252.
    max_speed_rad_s : float
        Motor speed limit, rad/s (default the XM430-W350 no-load speed, 4.82 rad/s).
    initial_angle_rad : float
        Physical pan angle at power-up, rad.
    zero_offset_counts : int
        Encoder count of the physical zero angle (same convention as the driver).
    seed : int
        Seed of the fault-injection random generator.
    reply_on_bad_crc : bool
        Answer a bad-CRC instruction with error 0x03 (True) or ignore it.
    clock : callable
        Monotonic time source in seconds (tests may inject one).
    ftdi_sysfs_root : str or os.PathLike, optional
        Emulate an FTDI adapter's latency timer: the simulator creates
        ``<root>/bus/usb-serial/devices/<pty name>/latency_timer`` holding ``16`` (the
        FTDI default, ms) and delays every reply by the value found there, as the
        adapter holds short replies until its timer expires.
        :func:`dhc_hardware.ftdi.set_low_latency` finds it with the same root.
    """

    def __init__(self, link_path=None, servo_id=1, max_speed_rad_s=ct.XM430_W350_NO_LOAD_SPEED_RAD_S,
                 initial_angle_rad=0.0, zero_offset_counts=ct.DEFAULT_ZERO_OFFSET_COUNTS, seed=0,
                 reply_on_bad_crc=True, clock=time.monotonic, ftdi_sysfs_root=None):
        if not 0 <= servo_id <= p.MAX_DEVICE_ID:
            raise HardwareConfigError(f"servo_id={servo_id} not in 0..252")
        if not (math.isfinite(max_speed_rad_s) and max_speed_rad_s > 0):
            raise HardwareConfigError(f"max_speed_rad_s={max_speed_rad_s} must be finite and > 0")
        if not math.isfinite(initial_angle_rad):
            raise HardwareConfigError(f"initial_angle_rad={initial_angle_rad} must be finite")
        self._link_path = os.fspath(link_path) if link_path is not None else None
        self._max_speed_counts_s = max_speed_rad_s / ct.RAD_PER_COUNT
        self._zero = int(zero_offset_counts)
        self._reply_on_bad_crc = reply_on_bad_crc
        self._clock = clock
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        self._master_fd = self._slave_fd = None
        self._slave_name = None
        self._parser = p.PacketParser(min_length=3)
        self._mem = bytearray(ct.TABLE_SIZE)
        self._counts = {f.name: 0 for f in dataclasses.fields(SimulatorCounters)}
        self._garbage = 0
        self._corrupt = 0
        self._drop_p = 0.0
        self._late_p = 0.0
        self._late_delay_s = 0.0
        self._outq = collections.deque()  # (release time, bytes): replies in line order
        self._boot_until = 0.0
        self._want_plugged = True
        self._plug_done = threading.Event()
        self._ftdi_root = os.fspath(ftdi_sysfs_root) if ftdi_sysfs_root is not None else None
        self._latency_file = None
        self._profile_speed = None  # counts/s of the move in progress (time-based profile)
        self._unresponsive = False
        self._pos = self._zero + initial_angle_rad / ct.RAD_PER_COUNT  # actual counts, float
        self._target = self._pos
        self._t_last = self._clock()
        self._t_boot = self._t_last
        self._power_up(servo_id)

    # ------------------------------------------------------------------ control table
    def _get(self, item):
        return item.decode(self._mem[item.address:item.address + item.size])

    def _set(self, item, value):
        self._mem[item.address:item.address + item.size] = item.encode(value)

    def _power_up(self, servo_id=None):
        self._t_boot = self._clock()  # Realtime Tick restarts
        self._profile_speed = None
        keep = bytes(self._mem[:ct.TORQUE_ENABLE.address])  # EEPROM survives a reboot
        for item in ct.ITEMS:
            self._set(item, item.initial)
        if servo_id is None:
            self._mem[:len(keep)] = keep
        else:
            self._set(ct.BY_NAME["id"], servo_id)
        self._pos = self._pos % ct.COUNTS_PER_REV  # absolute encoder: one turn only
        self._target = self._pos
        self._sync_registers()
        self._set(ct.GOAL_POSITION, self._get(ct.PRESENT_POSITION))

    def _sign(self):
        return -1 if self._get(ct.DRIVE_MODE) & ct.DRIVE_MODE_REVERSE else 1

    def _speed_counts_s(self):
        limit = self._max_speed_counts_s
        profile = self._get(ct.PROFILE_VELOCITY)
        vel_limit = self._get(ct.BY_NAME["velocity_limit"])
        time_based = self._get(ct.DRIVE_MODE) & ct.DRIVE_MODE_TIME_BASED
        if time_based and self._profile_speed is not None:
            limit = min(limit, self._profile_speed)  # Profile Velocity = duration of the move
        elif profile > 0 and not time_based:
            limit = min(limit, ct.velocity_units_to_rad_s(profile) / ct.RAD_PER_COUNT)
        if vel_limit > 0:
            limit = min(limit, ct.velocity_units_to_rad_s(vel_limit) / ct.RAD_PER_COUNT)
        return limit

    def _advance(self):
        now = self._clock()
        dt, self._t_last = max(0.0, now - self._t_last), now
        velocity = 0.0
        if self._get(ct.TORQUE_ENABLE):
            diff = self._target - self._pos
            speed = self._speed_counts_s()
            step = min(abs(diff), speed * dt)
            self._pos += math.copysign(step, diff)
            if self._pos != self._target:
                velocity = math.copysign(speed, diff)
        self._set(ct.PRESENT_VELOCITY,
                  self._sign() * round(velocity * ct.RAD_PER_COUNT / ct.RAD_S_PER_VELOCITY_UNIT))
        self._set(ct.BY_NAME["realtime_tick"], int((now - self._t_boot) * 1000) % 32768)
        self._sync_registers()

    def _sync_registers(self):
        offset, sign = self._get(ct.HOMING_OFFSET), self._sign()
        self._set(ct.PRESENT_POSITION, sign * round(self._pos) + offset)
        moving = bool(self._get(ct.TORQUE_ENABLE)) and self._pos != self._target
        self._set(ct.MOVING, int(moving))
        self._set(ct.BY_NAME["position_trajectory"], sign * round(self._target) + offset)

    def _write(self, address, data):
        """Validate then apply a write; return an ErrorNumber."""
        end = address + len(data)
        if end > ct.TABLE_SIZE:
            return p.ErrorNumber.ACCESS
        covered = 0
        updates = []
        torque_on = self._get(ct.TORQUE_ENABLE)
        for item in ct.ITEMS:
            lo, hi = item.address, item.address + item.size
            if hi <= address or lo >= end:
                continue
            if lo < address or hi > end:
                return p.ErrorNumber.DATA_LENGTH
            if not item.writable or (item.eeprom and torque_on):
                return p.ErrorNumber.ACCESS
            value = item.decode(data[lo - address:hi - address])
            if not item.minimum <= value <= item.maximum:
                return p.ErrorNumber.DATA_RANGE
            if item is ct.OPERATING_MODE and value not in _VALID_MODES:
                return p.ErrorNumber.DATA_RANGE
            if item is ct.GOAL_POSITION and self._get(ct.OPERATING_MODE) == ct.MODE_POSITION:
                if not (self._get(ct.BY_NAME["min_position_limit"]) <= value
                        <= self._get(ct.BY_NAME["max_position_limit"])):
                    return p.ErrorNumber.DATA_LIMIT
            if item is ct.TORQUE_ENABLE and value and self._get(ct.HARDWARE_ERROR_STATUS):
                return p.ErrorNumber.RESULT_FAIL
            covered += item.size
            updates.append((item, value))
        if covered != len(data):
            return p.ErrorNumber.ACCESS  # some byte falls in an undefined address
        for item, value in updates:
            self._apply(item, value)
        self._sync_registers()
        return p.ErrorNumber.NONE

    def _apply(self, item, value):
        old = self._get(item)
        self._set(item, value)
        if item is ct.TORQUE_ENABLE and value and not old:
            if self._get(ct.OPERATING_MODE) == ct.MODE_POSITION:
                self._pos %= ct.COUNTS_PER_REV
            self._target = self._pos
            self._sync_registers()
            self._set(ct.GOAL_POSITION, self._get(ct.PRESENT_POSITION))
        elif item is ct.TORQUE_ENABLE and not value:
            self._target = self._pos
        elif item is ct.OPERATING_MODE and value != old:
            self._set(ct.PROFILE_VELOCITY, 0)
            self._set(ct.PROFILE_ACCELERATION, 0)
            if value == ct.MODE_POSITION:
                self._pos %= ct.COUNTS_PER_REV
        elif item is ct.GOAL_POSITION and self._get(ct.TORQUE_ENABLE):
            self._target = self._sign() * (value - self._get(ct.HOMING_OFFSET))
            duration_ms = self._get(ct.PROFILE_VELOCITY)
            self._profile_speed = None
            if self._get(ct.DRIVE_MODE) & ct.DRIVE_MODE_TIME_BASED and duration_ms > 0:
                self._profile_speed = max(abs(self._target - self._pos) / (duration_ms * 1e-3), 1e-9)

    # ------------------------------------------------------------------ instructions
    def _status(self, error, params=b""):
        if self._get(ct.HARDWARE_ERROR_STATUS):
            error |= p.ALERT_BIT
        return p.encode_status(self._get(ct.BY_NAME["id"]), error, params)

    def _wants_reply(self, instruction):
        level = self._get(ct.STATUS_RETURN_LEVEL)
        if instruction == p.Instruction.PING:
            return True
        if instruction in (p.Instruction.READ, p.Instruction.SYNC_READ):
            return level >= 1
        return level >= 2

    def _read(self, params):
        if len(params) != 4:
            return self._status(p.ErrorNumber.DATA_LENGTH)
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        if length == 0:
            return self._status(p.ErrorNumber.DATA_LENGTH)
        if address + length > ct.TABLE_SIZE:
            return self._status(p.ErrorNumber.ACCESS)
        return self._status(0, bytes(self._mem[address:address + length]))

    def _handle(self, packet):
        """Execute one instruction packet; return the reply bytes or None."""
        my_id = self._get(ct.BY_NAME["id"])
        inst, params = packet.instruction, packet.params
        broadcast = packet.packet_id == p.BROADCAST_ID
        if packet.packet_id != my_id and not broadcast:
            return None
        self._advance()
        reply = None
        if inst == p.Instruction.PING:
            model = self._get(ct.MODEL_NUMBER)
            reply = self._status(0, bytes([model & 0xFF, model >> 8, self._get(ct.FIRMWARE_VERSION)]))
        elif inst == p.Instruction.READ:
            reply = None if broadcast else self._read(params)
        elif inst == p.Instruction.WRITE:
            error = (p.ErrorNumber.DATA_LENGTH if len(params) < 3
                     else self._write(params[0] | params[1] << 8, params[2:]))
            reply = None if broadcast else self._status(error)
        elif inst == p.Instruction.REBOOT:
            self._power_up()
            self._counts["power_ups"] += 1
            reply = None if broadcast else self._status(0)
        elif inst == p.Instruction.SYNC_READ and broadcast:
            if len(params) > 4 and my_id in params[4:]:
                reply = self._read(params[:4])
        elif inst == p.Instruction.SYNC_WRITE and broadcast:
            reply = self._sync_write(params, my_id)
        elif not broadcast:
            reply = self._status(p.ErrorNumber.INSTRUCTION)
        if reply is not None and not self._wants_reply(inst):
            reply = None
        return reply

    def _sync_write(self, params, my_id):
        if len(params) < 4:
            return None
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        step = 1 + length
        for i in range(4, len(params) - length, step):
            if params[i] == my_id:
                self._write(address, params[i + 1:i + step])
        return None

    # ------------------------------------------------------------------ I/O thread
    def _send(self, reply):
        if self._drop_p > 0 and self._rng.random() < self._drop_p:
            self._counts["replies_dropped"] += 1
            return
        if self._corrupt:
            self._corrupt -= 1
            reply = reply[:-2] + bytes([reply[-2] ^ 0xFF, reply[-1] ^ 0xFF])
            self._counts["replies_corrupted"] += 1
        if self._garbage:
            # Garbage never holds 0xFF, so it cannot fake a header before the reply.
            reply = bytes(self._rng.randrange(0, 0xFF) for _ in range(self._garbage)) + reply
            self._garbage = 0
        now = self._clock()
        delay = self._latency_s()
        if self._late_p > 0 and self._rng.random() < self._late_p:
            delay += self._late_delay_s
            self._counts["replies_late"] += 1
        release = now + delay
        if self._outq:  # one line: a reply never overtakes an earlier, delayed one
            release = max(release, self._outq[-1][0])
        self._outq.append((release, reply))
        self._flush_out()

    def _latency_s(self):
        if self._latency_file is None:
            return 0.0
        try:
            with open(self._latency_file) as fh:
                ms = int(fh.read().strip() or 0)
        except (OSError, ValueError):
            ms = 16
        self._counts["latency_ms"] = ms
        return ms * 1e-3

    def _flush_out(self):
        """Write the replies that are due (I/O thread or request context, lock held)."""
        now = self._clock()
        while self._outq and self._outq[0][0] <= now:
            _, reply = self._outq.popleft()
            if self._master_fd is None:
                self._counts["replies_dropped"] += 1
                continue
            try:
                written = os.write(self._master_fd, reply)
            except BlockingIOError:  # the client does not read: the line drops the reply
                written = 0
            except OSError:
                written = 0
            if written < len(reply):
                logger.warning("servo simulator: pty full, reply truncated to %d bytes", written)
                self._counts["replies_dropped"] += 1
                continue
            self._counts["replies_sent"] += 1

    def _process(self, data):
        with self._lock:
            if self._unresponsive or self._clock() < self._boot_until:
                return
            self._parser.feed(data)
            while True:
                try:
                    packet = self._parser.next_packet()
                except p.CrcMismatchError as exc:
                    self._counts["bad_crc_received"] += 1
                    if self._reply_on_bad_crc and exc.packet_id == self._get(ct.BY_NAME["id"]):
                        self._send(self._status(p.ErrorNumber.CRC))
                    continue
                except p.ProtocolError as exc:
                    logger.debug("simulator dropped bytes: %s", exc)
                    continue
                if packet is None:
                    return
                self._counts["packets_received"] += 1
                reply = self._handle(packet)
                if reply is not None:
                    self._send(reply)

    def _run(self):
        while not self._stop.is_set():
            try:
                if self._want_plugged != (self._master_fd is not None):
                    with self._lock:
                        if self._want_plugged:
                            self._open_pty()
                        else:
                            self._close_fds()
                    self._plug_done.set()
                fd = self._master_fd
                if fd is None:
                    time.sleep(0.002)
                    continue
                timeout = 0.005
                with self._lock:
                    if self._outq:
                        timeout = min(timeout, max(0.0, self._outq[0][0] - self._clock()))
                ready, _, _ = select.select([fd], [], [], timeout)
                if ready:
                    self._process(os.read(fd, 4096))
                with self._lock:
                    self._flush_out()
            except BlockingIOError:
                continue
            except OSError as exc:
                if not self._stop.is_set():
                    logger.error("servo simulator I/O stopped: %s", exc)
                return
            except Exception:  # a bug here must be visible, not a silent dead servo
                logger.exception("servo simulator thread crashed")
                return

    @property
    def port(self):
        """str: path a client opens (``link_path`` if given, else the pty slave)."""
        return self._link_path or self._slave_name

    def _open_pty(self):
        try:
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            name = os.ttyname(slave)
        except OSError as exc:
            raise TransportError(f"cannot open a pty: {exc}") from exc
        if self._link_path is not None:
            if os.path.lexists(self._link_path) and not os.path.islink(self._link_path):
                os.close(master)
                os.close(slave)
                raise HardwareConfigError(f"link_path={self._link_path!r} exists and is not a symlink")
            tmp = f"{self._link_path}.{os.getpid()}.tmp"
            os.symlink(name, tmp)
            os.replace(tmp, self._link_path)
        self._master_fd, self._slave_fd, self._slave_name = master, slave, name
        self._parser.reset()
        self._outq.clear()
        self._counts["plug_count"] += 1
        if self._ftdi_root is not None:
            folder = os.path.join(self._ftdi_root, "bus", "usb-serial", "devices",
                                  os.path.basename(name))
            os.makedirs(folder, exist_ok=True)
            self._latency_file = os.path.join(folder, "latency_timer")
            with open(self._latency_file, "w") as fh:
                fh.write("16\n")  # the FTDI default, ms

    def start(self):
        """Open the pty, create the symlink and start answering. Returns self."""
        if self._thread is not None:
            return self
        self._open_pty()
        with self._lock:
            self._t_last = self._t_boot = self._clock()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="servo-simulator", daemon=True)
        self._thread.start()
        logger.info("servo simulator id %d on %s", self._get(ct.BY_NAME["id"]), self.port)
        return self

    def _close_fds(self):
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                os.close(fd)
        self._master_fd = self._slave_fd = None
        if self._link_path and os.path.islink(self._link_path) \
                and os.readlink(self._link_path) == self._slave_name:
            os.unlink(self._link_path)

    def stop(self):
        """Stop the thread, close the pty and remove the symlink."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        self._close_fds()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------------ ground truth
    def angle(self):
        """float: true physical pan angle now, rad (continuous, not quantised)."""
        with self._lock:
            self._advance()
            return ct.counts_to_radians(self._pos, self._zero)

    def register(self, name):
        """int: current value of control-table item ``name`` (see control_table.ITEMS)."""
        with self._lock:
            self._advance()
            return self._get(ct.BY_NAME[name])

    def counters(self):
        """SimulatorCounters: snapshot of the traffic counters."""
        with self._lock:
            return SimulatorCounters(**self._counts)

    # ------------------------------------------------------------------ faults
    def inject_garbage(self, n):
        """Prefix the next reply with ``n`` random bytes (never 0xFF)."""
        with self._lock:
            self._garbage = int(n)

    def corrupt_next_reply(self, count=1):
        """Send the next ``count`` replies with a wrong CRC."""
        with self._lock:
            self._corrupt = int(count)

    def set_drop_probability(self, probability):
        """Lose each reply with this probability (the instruction is still executed)."""
        if not 0.0 <= probability <= 1.0:
            raise HardwareConfigError(f"probability={probability} not in [0, 1]")
        with self._lock:
            self._drop_p = float(probability)

    def set_unresponsive(self, unresponsive):
        """Ignore every incoming byte (True) or answer again (False)."""
        with self._lock:
            self._unresponsive = bool(unresponsive)
            self._parser.reset()

    def brown_out(self, boot_time_s=0.05):
        """A power dip: the servo restarts as after a reboot (RAM back to its defaults,
        torque off, Goal Position = present position, Realtime Tick from 0, position
        within one turn) and ignores the bus for ``boot_time_s`` while it boots."""
        if not (math.isfinite(boot_time_s) and boot_time_s >= 0):
            raise HardwareConfigError(f"boot_time_s={boot_time_s} must be finite and >= 0")
        with self._lock:
            self._advance()
            self._power_up()
            self._counts["power_ups"] += 1
            self._boot_until = self._clock() + boot_time_s
            self._parser.reset()

    def set_late_replies(self, probability, delay_s):
        """Delay each reply by ``delay_s`` with this probability (seeded generator).

        Later replies queue behind a delayed one, as on a real line: a reply is never
        overtaken, so a late reply arrives before the answers to later requests.
        """
        if not 0.0 <= probability <= 1.0:
            raise HardwareConfigError(f"probability={probability} not in [0, 1]")
        if not (math.isfinite(delay_s) and delay_s >= 0):
            raise HardwareConfigError(f"delay_s={delay_s} must be finite and >= 0")
        with self._lock:
            self._late_p, self._late_delay_s = float(probability), float(delay_s)

    def _request_plug(self, plugged):
        if self._thread is None:
            raise TransportError("simulator not started")
        if plugged == (self._master_fd is not None):
            return
        self._plug_done.clear()
        self._want_plugged = plugged
        if not self._plug_done.wait(timeout=2.0):
            raise TransportError("simulator thread did not (un)plug the pty in time")

    def unplug(self):
        """Pull the USB adapter: the pty closes and the link disappears. The servo, on
        its own supply, keeps its state (torque, goal, motion)."""
        self._request_plug(False)

    def replug(self):
        """Plug the adapter back: a new pty (new /dev/pts/N), the link points at it."""
        self._request_plug(True)

    @property
    def is_plugged(self):
        """bool: the pty exists."""
        return self._master_fd is not None

    def set_register(self, name, value):
        """Set a control-table item directly, as DYNAMIXEL Wizard would have left it
        (EEPROM included, whatever the torque); e.g. ``set_register("drive_mode", 1)``."""
        item = ct.BY_NAME[name]
        if not item.minimum <= value <= item.maximum:
            raise HardwareConfigError(f"{name}={value} outside {item.minimum}..{item.maximum}")
        with self._lock:
            self._advance()
            self._set(item, value)
            self._sync_registers()

    def inject_hardware_error(self, bits):
        """Latch Hardware Error Status bits (e.g. HW_ERROR_OVERLOAD); torque turns off.

        Replies then carry the alert bit until a reboot instruction clears it.
        """
        with self._lock:
            self._advance()
            self._set(ct.HARDWARE_ERROR_STATUS, self._get(ct.HARDWARE_ERROR_STATUS) | bits)
            if bits & self._get(ct.BY_NAME["shutdown"]):
                self._apply(ct.TORQUE_ENABLE, 0)
                self._sync_registers()
