"""A simulated iRobot Create that speaks the Open Interface over a pseudo-terminal.

Any OI client (the dhc driver through pyserial, a terminal program, libcreate...)
opens :attr:`CreateSimulator.link_path`, a symlink to the current ``/dev/pts/N``
kept stable across :meth:`~CreateSimulator.unplug` / :meth:`~CreateSimulator.replug`
like udev's ``/dev/serial/by-id`` links. The device behaviour is
:class:`~dhc_hardware.create.sim_model.CreateModel` (see there for what is modelled);
this module adds the pty, a thread integrating the kinematics in steps of at most
1 / ``physics_rate_hz`` (200 Hz by default), the 15 ms stream clock and fault
injection. All random faults draw from one ``random.Random(seed)``.
"""
from __future__ import annotations

import collections
import dataclasses
import errno
import fcntl
import logging
import math
import os
import random
import select
import shutil
import tempfile
import threading
import time
import tty

from dhc_hardware.create import protocol
from dhc_hardware.create.packets import CREATE1, CREATE2, OIMode
from dhc_hardware.create.sim_model import CreateModel
from dhc_hardware.errors import DeviceStateError, HardwareConfigError, TransportError

logger = logging.getLogger(__name__)

_CLIFFS = ("left", "front_left", "front_right", "right")


@dataclasses.dataclass(frozen=True)
class LoggedCommand:
    """A command received by the simulator (``t_s`` on ``time.monotonic``)."""

    t_s: float
    opcode: int
    data: bytes


@dataclasses.dataclass(frozen=True)
class SimulatorStats:
    """Counters of a simulator run."""

    frames_sent: int
    bytes_sent: int
    bytes_dropped: int
    garbage_bytes_sent: int
    commands_received: int
    unknown_bytes_received: int
    overflowed_frames: int
    plug_count: int


class CreateSimulator:
    """Threaded pty front end of a simulated Create.

    Parameters
    ----------
    model : str
        ``"create2"`` (default) or ``"create1"``.
    link_path : str, optional
        Path of the stable symlink to the pty; default ``<tempdir>/create`` in a fresh
        temporary directory removed by :meth:`stop`. An existing non-symlink file at
        that path is refused.
    seed : int
        Seed of the random faults (garbage content and position, dropped bytes).
    physics_rate_hz : float
        Minimum integration rate (>= 200).
    speed_model : str
        ``"quantized"`` (default) or ``"exact"``, see :mod:`.sim_model`.
    pose : tuple of 3 float
        Initial ground-truth pose (x m, y m, theta rad).
    """

    def __init__(self, model=CREATE2, link_path=None, seed=0, physics_rate_hz=200.0,
                 speed_model="quantized", pose=(0.0, 0.0, 0.0), **model_kw):
        if not isinstance(physics_rate_hz, (int, float)) or not physics_rate_hz >= 200:
            raise HardwareConfigError(f"physics_rate_hz: must be >= 200, got {physics_rate_hz!r}")
        self._model = CreateModel(model, speed_model=speed_model, pose=pose, **model_kw)
        self.model = model
        self._decoder = protocol.CommandDecoder(model)
        self._dt_max = 1.0 / float(physics_rate_hz)
        self._rng = random.Random(seed)
        self._own_dir = None
        if link_path is None:
            self._own_dir = tempfile.mkdtemp(prefix="dhc-create-sim-")
            link_path = os.path.join(self._own_dir, "create")
        link_path = os.path.abspath(os.fspath(link_path))
        if os.path.lexists(link_path) and not os.path.islink(link_path):
            raise HardwareConfigError(f"link_path: {link_path} exists and is not a symlink")
        self._link = link_path
        self._lock = threading.RLock()
        self._master = self._slave = None
        self._pty_path = None
        self._plug_requested = True
        self._fd_done = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        for fd in (self._wake_r, self._wake_w):
            fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_NONBLOCK)
        self._thread = None
        self._running = threading.Event()
        self._garbage = bytearray()
        self._drop_p = 0.0
        self._lose = {}                 # opcode -> commands still to lose
        self._stall_until = 0.0
        self._cut = None
        self._replug_at = None
        self._log = collections.deque(maxlen=4096)
        self._frames_sent = self._bytes_sent = self._bytes_dropped = 0
        self._garbage_sent = self._commands = self._plug_count = 0
        self._last_t = None
        self._closed = False

    # ------------------------------------------------------------------ lifecycle
    def start(self):
        """Create the pty + symlink and start the simulation thread. Returns self."""
        if self._closed:
            raise DeviceStateError("simulator was stopped; create a new one")
        if self._thread is not None:
            return self
        self._open_pty()
        self._running.set()
        self._last_t = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"create-sim:{self._link}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self):
        """Stop the thread, close the pty and remove the symlink (and own temp dir)."""
        if self._thread is not None:
            self._running.clear()
            self._wake()
            self._thread.join(timeout=5.0)
            self._thread = None
        self._close_pty()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_r = self._wake_w = -1
        if self._own_dir is not None:
            shutil.rmtree(self._own_dir, ignore_errors=True)
            self._own_dir = None
        self._closed = True

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------------ pty
    @property
    def link_path(self):
        """Stable path to open (a symlink to the current pty slave)."""
        return self._link

    @property
    def pty_path(self):
        """Current ``/dev/pts/N`` (None while unplugged)."""
        return self._pty_path

    @property
    def is_plugged(self):
        """True while the pty exists."""
        return self._master is not None

    def _open_pty(self):
        master, slave = os.openpty()
        tty.setraw(slave)
        fcntl.fcntl(master, fcntl.F_SETFL, fcntl.fcntl(master, fcntl.F_GETFL) | os.O_NONBLOCK)
        path = os.ttyname(slave)
        tmp = f"{self._link}.{os.getpid()}.{id(self)}.tmp"
        os.symlink(path, tmp)
        os.replace(tmp, self._link)
        self._master, self._slave, self._pty_path = master, slave, path
        self._plug_count += 1
        # no decoder reset: the robot's OI parser is on the far side of the cable and
        # keeps a half-received command across a reconnect (it has no serial watchdog)
        logger.info("create simulator %s -> %s", self._link, path)

    def _close_pty(self):
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = self._pty_path = None
        if os.path.islink(self._link):
            try:
                os.unlink(self._link)
            except FileNotFoundError:
                pass

    def _request_plug(self, plugged):
        """Ask the I/O thread (the only one touching the fds) to (un)plug, and wait."""
        if self._thread is None:
            if plugged and self._master is None and not self._closed:
                self._open_pty()
            elif not plugged:
                self._close_pty()
            return
        if plugged == (self._master is not None):
            return
        self._fd_done.clear()
        self._plug_requested = plugged
        self._wake()
        if not self._fd_done.wait(timeout=2.0):
            raise TransportError("simulator thread did not (un)plug the pty in time")

    def unplug(self):
        """Close the pty and remove the symlink, like pulling the USB cable."""
        self._request_plug(False)

    def replug(self):
        """Create a new pty (new /dev/pts/N) and point the symlink at it."""
        self._request_plug(True)

    def _wake(self):
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    # ------------------------------------------------------------------ faults
    def inject_garbage(self, n_bytes):
        """Send ``n_bytes`` random bytes inside the next stream frame (line noise).

        The frame is split at a random point, so it arrives corrupt. Without an
        active stream the bytes are sent at once.
        """
        if isinstance(n_bytes, bool) or not isinstance(n_bytes, int) or not 0 < n_bytes <= 65536:
            raise HardwareConfigError(f"n_bytes: must be an int in 1..65536, got {n_bytes!r}")
        with self._lock:
            self._garbage += bytes(self._rng.getrandbits(8) for _ in range(n_bytes))

    def cut_link(self, keep_bytes, opcode=None, replug_after_s=None):
        """Let the link die in the middle of a command.

        The next command starting with ``opcode`` (any next bytes if None) reaches
        the robot only up to its first ``keep_bytes`` bytes (opcode included); the
        rest of it and everything after is lost and the pty is unplugged, like a
        cable pulled or a USB adapter resetting mid-write. The robot's OI parser keeps
        the partial command (see :meth:`pending_command`) and will take the next bytes
        it receives as the missing data. ``replug_after_s`` replugs automatically.
        """
        if isinstance(keep_bytes, bool) or not isinstance(keep_bytes, int) or keep_bytes < 1:
            raise HardwareConfigError(f"keep_bytes: must be an int >= 1, got {keep_bytes!r}")
        if opcode is not None and (isinstance(opcode, bool) or not isinstance(opcode, int)
                                   or not 0 <= opcode <= 255):
            raise HardwareConfigError(f"opcode: must be a byte value or None, got {opcode!r}")
        if replug_after_s is not None and not (isinstance(replug_after_s, (int, float))
                                               and math.isfinite(replug_after_s)
                                               and replug_after_s >= 0):
            raise HardwareConfigError(f"replug_after_s: must be seconds >= 0, got {replug_after_s!r}")
        with self._lock:
            self._cut = {"keep": keep_bytes, "opcode": opcode, "seen": 0,
                         "armed": opcode is None, "replug_after_s": replug_after_s}

    def lose_commands(self, opcode, count=1):
        """The next ``count`` commands with ``opcode`` never reach the OI (lost on the
        wire, or the OI busy): e.g. a lost Safe (131) leaves the robot in Passive with no
        hazard to explain it."""
        if isinstance(opcode, bool) or not isinstance(opcode, int) or not 0 <= opcode <= 255:
            raise HardwareConfigError(f"opcode: must be a byte value, got {opcode!r}")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise HardwareConfigError(f"count: must be an int >= 1, got {count!r}")
        with self._lock:
            self._lose[opcode] = self._lose.get(opcode, 0) + count

    def pending_command(self):
        """bytes: a partially received command waiting in the OI parser (b"" if none)."""
        with self._lock:
            return self._decoder.pending

    def set_drop_probability(self, p):
        """Drop each outgoing byte with probability ``p`` (0 <= p <= 1)."""
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
            raise HardwareConfigError(f"p: must be in [0, 1], got {p!r}")
        with self._lock:
            self._drop_p = float(p)

    def stall_stream(self, stall):
        """Stop sending stream frames: ``True`` until ``stall_stream(False)``, or for a
        number of seconds. Replies to Sensors / Query List are still sent."""
        if isinstance(stall, bool):
            until = math.inf if stall else 0.0
        elif isinstance(stall, (int, float)) and math.isfinite(stall) and stall > 0:
            until = time.monotonic() + float(stall)
        else:
            raise HardwareConfigError(f"stall: expected bool or seconds > 0, got {stall!r}")
        with self._lock:
            self._stall_until = until

    def set_wheel_drop(self, dropped, side="both"):
        """Raise / clear a wheel drop: side ``"left"``, ``"right"``, ``"both"`` or
        ``"caster"`` (Create 1 only)."""
        if side not in ("left", "right", "both", "caster") or (side == "caster"
                                                             and self.model != CREATE1):
            raise HardwareConfigError(f"side: {side!r} not valid for {self.model}")
        with self._lock:
            m = self._model
            if side in ("left", "both"):
                m.drop_left = bool(dropped)
            if side in ("right", "both"):
                m.drop_right = bool(dropped)
            if side == "caster":
                m.drop_caster = bool(dropped)

    def set_cliff(self, active, sensor=None):
        """Raise / clear a cliff on ``sensor`` (one of left, front_left, front_right,
        right) or on all four if ``sensor`` is None."""
        if sensor is not None and sensor not in _CLIFFS:
            raise HardwareConfigError(f"sensor: {sensor!r} not in {_CLIFFS}")
        with self._lock:
            for i, name in enumerate(_CLIFFS):
                if sensor is None or sensor == name:
                    self._model.cliffs[i] = bool(active)

    def set_bump(self, left, right):
        """Set the left / right bumper switches."""
        with self._lock:
            self._model.bump_left, self._model.bump_right = bool(left), bool(right)

    # ------------------------------------------------------------------ ground truth
    def pose(self):
        """Ground-truth pose (x m, y m, theta rad) in the simulator's world frame."""
        with self._lock:
            return (self._model.x, self._model.y, self._model.theta)

    def set_pose(self, x_m, y_m, theta_rad):
        """Teleport the robot (encoders are not touched)."""
        vals = (x_m, y_m, theta_rad)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise HardwareConfigError(f"pose: values must be finite numbers, got {vals!r}")
        with self._lock:
            self._model.x, self._model.y, self._model.theta = (float(v) for v in vals)

    @property
    def mode(self):
        """Current :class:`~dhc_hardware.create.packets.OIMode`."""
        with self._lock:
            return self._model.mode

    @property
    def passive_reason(self):
        """Why Safe mode fell back to Passive (``"wheel drop"``, ``"cliff"``) or None."""
        with self._lock:
            return self._model.passive_reason

    def wheel_speeds_mm_s(self):
        """Actual (left, right) wheel speeds in mm/s (after the speed model)."""
        with self._lock:
            return (self._model.left_mm_s, self._model.right_mm_s)

    def requested_wheel_speeds_mm_s(self):
        """Last commanded (left, right) wheel speeds in mm/s."""
        with self._lock:
            return (self._model.req_left, self._model.req_right)

    def encoder_counts(self):
        """(left, right) int16 encoder counts as the robot reports them (Create 2)."""
        with self._lock:
            return self._model.encoder_counts()

    def battery_charge_mah(self):
        """Remaining battery charge (mAh, float)."""
        with self._lock:
            return self._model.charge_mah

    def stream_ids(self):
        """Packet ids currently streamed (empty tuple if none)."""
        with self._lock:
            return self._model.stream_ids

    def command_log(self):
        """The last 4096 received commands, oldest first (tuple of LoggedCommand)."""
        with self._lock:
            return tuple(self._log)

    def stats(self):
        """Return :class:`SimulatorStats`."""
        with self._lock:
            return SimulatorStats(self._frames_sent, self._bytes_sent, self._bytes_dropped,
                                  self._garbage_sent, self._commands, self._decoder.unknown_bytes,
                                  self._model.overflowed_frames, self._plug_count)

    # ------------------------------------------------------------------ thread
    def _advance(self, now):
        t = self._last_t
        while now - t > 1e-9:
            dt = min(self._dt_max, now - t)
            self._model.step(dt)
            t += dt
        self._last_t = now

    def _run(self):
        while self._running.is_set():
            try:
                self._loop()
            except Exception:  # keep simulating: a fake world must not lose its robot
                logger.exception("create simulator loop failed")
                time.sleep(0.01)

    def _loop(self):
        period = protocol.STREAM_PERIOD_S
        next_frame = time.monotonic() + period
        while self._running.is_set():
            if self._plug_requested != (self._master is not None):
                with self._lock:
                    if self._plug_requested:
                        self._open_pty()
                    else:
                        self._close_pty()
                self._fd_done.set()
            now = time.monotonic()
            timeout = max(0.0, min(next_frame, now + self._dt_max) - now)
            fds = [self._wake_r] + ([self._master] if self._master is not None else [])
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                ready = []
            data = b""
            if self._wake_r in ready:
                try:
                    os.read(self._wake_r, 512)
                except OSError:
                    pass
            if self._master is not None and self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""
            out = bytearray()
            with self._lock:
                now = time.monotonic()
                if self._replug_at is not None and now >= self._replug_at:
                    self._replug_at = None
                    self._plug_requested = True
                self._advance(now)
                cut = False
                if self._cut is not None and data:
                    data, cut = self._apply_cut(data, out)
                for cmd in self._decoder.feed(data):
                    if self._lost(cmd):
                        continue
                    self._commands += 1
                    self._log.append(LoggedCommand(now, cmd.opcode, cmd.data))
                    out += self._model.handle(cmd)
                if now >= next_frame:
                    next_frame += period
                    if next_frame < now:
                        next_frame = now + period
                    frame = None if now < self._stall_until else self._model.stream_frame()
                    if frame is not None:
                        self._frames_sent += 1
                        out += self._with_garbage(frame)
                if self._garbage and not self._model.stream_ids:
                    out += self._with_garbage(b"")
                if out:
                    self._write(bytes(out))
                if cut:
                    after = self._cut["replug_after_s"]
                    self._cut = None
                    self._close_pty()
                    self._plug_requested = False
                    self._replug_at = None if after is None else now + after
                    logger.info("create simulator: link cut, %r pending in the OI",
                                self._decoder.pending)

    def _apply_cut(self, data, out):
        """Bytes of ``data`` that reach the OI before an armed cut fires, and whether it did."""
        cut = self._cut
        if not cut["armed"]:
            pos = 0
            while pos < len(data):  # find the opcode at a command boundary
                if data[pos] == cut["opcode"] and not self._decoder.pending:
                    cut["armed"] = True
                    break
                self._feed_one(data[pos], out)
                pos += 1
            if not cut["armed"]:
                return b"", False
            data = data[pos:]
        take = cut["keep"] - cut["seen"]
        cut["seen"] += min(take, len(data))
        return bytes(data[:take]), cut["seen"] >= cut["keep"]

    def _lost(self, cmd):
        left = self._lose.get(cmd.opcode, 0)
        if left:
            self._lose[cmd.opcode] = left - 1
        return bool(left)

    def _feed_one(self, byte, out):
        now = time.monotonic()
        for cmd in self._decoder.feed(bytes((byte,))):
            if self._lost(cmd):
                continue
            self._commands += 1
            self._log.append(LoggedCommand(now, cmd.opcode, cmd.data))
            out += self._model.handle(cmd)

    def _with_garbage(self, frame):
        if not self._garbage:
            return frame
        junk = bytes(self._garbage)
        self._garbage.clear()
        self._garbage_sent += len(junk)
        cut = self._rng.randint(1, len(frame) - 1) if len(frame) > 1 else len(frame)
        return frame[:cut] + junk + frame[cut:]

    def _write(self, data):
        if self._drop_p > 0.0:
            rnd = self._rng.random
            kept = bytes(b for b in data if rnd() >= self._drop_p)
            self._bytes_dropped += len(data) - len(kept)
            data = kept
        if self._master is None:
            self._bytes_dropped += len(data)
            return
        try:
            n = os.write(self._master, data)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                logger.warning("create simulator write failed: %s", exc)
            n = 0
        self._bytes_sent += n
        self._bytes_dropped += len(data) - n


def mode_name(mode):
    """Readable name of an OI mode value."""
    try:
        return OIMode(mode).name.lower()
    except ValueError:
        return f"unknown({mode})"
