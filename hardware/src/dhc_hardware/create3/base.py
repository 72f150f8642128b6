"""Safety logic of the Create 3 bridge, free of ROS.

The Create 3 is driven through its own ROS 2 topics: a velocity command goes out on its
``cmd_vel``, odometry and hazards come back on ``odom`` and ``hazard_detection``. The
bridge node feeds what arrives into :class:`Create3Base` (``on_odometry``,
``on_hazards``, ``on_kidnap``, ...) and gives it a ``send(v_mps, w_radps)`` callable
that publishes to the robot. :class:`Create3Base` keeps the contract of
:class:`dhc_hardware.create.driver.CreateDriver` towards the rest of the stack:

* clamping: the forward speed to ``max_speed_mps`` (at most the robot's 0.306 m/s),
  each wheel to ``max_wheel_speed_mps`` (keeping the curvature, as the Create 2 driver
  does) and the turn rate to the robot's 1.9 rad/s;
* deadman: a zero command is sent once no :meth:`Create3Base.set_velocity` came for
  ``deadman_timeout_s`` (the robot's own timeout, 0.5 s, stays as a second line);
* hazard latch, the Create 2's Passive fall-back: a cliff, a wheel drop or the robot
  being picked up (kidnap) stops the wheels and refuses commands until
  :meth:`Create3Base.resume_safe` (or, with ``auto_resume_safe``, until the hazard has
  been clear for ``auto_resume_delay_s``); bumps, stalls, the backup limit and object
  proximity are reported, and the robot's own reflexes handle them;
* no feedback: no odometry for ``feedback_timeout_s`` (an odom stall, the robot gone
  from the network) stops the wheels and refuses commands;
* while it holds the robot (hazard, no feedback, confirming a stop) the zero command is
  repeated every 0.1 s: the robot subscribes ``cmd_vel`` best effort, a single message
  can be lost on Wi-Fi;
* stop confirmation: after the first odometry, after a stall and after a resume, a
  zero command is sent and commands are refused until the robot's odometry shows it
  stopped (|v| and |w| below ``stop_speed_tolerance``): a bridge knows nothing about
  the robot until it has read it back.

All times come from an injected ``clock`` (s, monotonic); :meth:`Create3Base.tick` must
be called periodically (the bridge calls it at its odometry rate).
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time

from dhc_hardware.errors import DeviceStateError, HardwareConfigError

#: Hazard types of irobot_create_msgs/msg/HazardDetection (``type`` field).
HAZARD_BACKUP_LIMIT, HAZARD_BUMP, HAZARD_CLIFF, HAZARD_STALL, HAZARD_WHEEL_DROP, HAZARD_OBJECT_PROXIMITY = range(6)
HAZARD_NAMES = {HAZARD_BACKUP_LIMIT: "backup limit", HAZARD_BUMP: "bump", HAZARD_CLIFF: "cliff",
                HAZARD_STALL: "stall", HAZARD_WHEEL_DROP: "wheel drop",
                HAZARD_OBJECT_PROXIMITY: "object proximity"}
#: The robot's limits (create3_sim motion_control, safety_override "none").
CREATE3_MAX_WHEEL_SPEED_MPS = 0.306
CREATE3_MAX_ANGULAR_RADPS = 1.9
CREATE3_WHEEL_BASE_M = 0.233
#: Hazards that latch the bridge (the Create 2 falls back to Passive on these).
LATCHING = (HAZARD_CLIFF, HAZARD_WHEEL_DROP)
#: While the bridge holds the robot (hazard, no feedback, confirming a stop) it repeats the
#: zero command this often, s: the robot's cmd_vel subscription is best effort.
ZERO_REPEAT_PERIOD_S = 0.1


@dataclasses.dataclass(frozen=True)
class Hazard:
    """One detection of ``hazard_detection``: its type and the frame of its sensor."""

    type: int
    frame_id: str = ""


@dataclasses.dataclass(frozen=True)
class VelocityCommandResult:
    """What :meth:`Create3Base.set_velocity` did with a command."""

    sent: bool
    clamped: bool
    v_mps: float
    w_radps: float
    reason: str | None = None


@dataclasses.dataclass(frozen=True)
class Create3Status:
    """Snapshot of the bridge state.

    ``state`` is one of ``"connecting"`` (no odometry yet), ``"confirming stop"``,
    ``"ok"``, ``"hazard"`` (latched; ``stop_reason`` says why), ``"no feedback"``,
    ``"closed"``.
    """

    state: str
    stop_reason: str
    bumps: tuple
    """(left, right)."""
    wheel_drops: tuple
    """(left, right)."""
    cliffs: tuple
    """(left, front_left, front_right, right)."""
    active_hazards: tuple
    """Names of the hazards in the last ``hazard_detection``."""
    kidnapped: bool
    docked: bool | None
    odom_age_s: float | None
    hazard_age_s: float | None
    odom_messages: int
    hazard_messages: int
    feedback_losses: int
    stop_sequences: int
    last_stop_confirm_s: float | None
    commands_clamped: int
    commands_rejected: int
    deadman_stops: int
    hazard_stops: int
    auto_resumes: int
    command: tuple
    """Last (v m/s, w rad/s) sent to the robot."""


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise HardwareConfigError(f"{name}: must be a finite number > 0, got {value!r}")
    return float(value)


class Create3Base:
    """The bridge's state machine (see the module docstring).

    Parameters
    ----------
    send : callable
        ``send(v_mps, w_radps)`` publishes one velocity command to the robot.
    deadman_timeout_s, feedback_timeout_s, auto_resume_delay_s : float
        s.
    max_speed_mps : float
        Forward speed limit, m/s; larger than the robot's 0.306 is refused.
    max_wheel_speed_mps : float
        Per-wheel speed limit, m/s, at most 0.306.
    wheel_base_m : float
        m (Create 3: 0.233).
    stop_speed_tolerance : float
        |v| (m/s) and |w| (rad/s) below which the robot's odometry counts as stopped.
    auto_resume_safe : bool
        Clear a hazard latch by itself once the hazard is gone for ``auto_resume_delay_s``.
    clock : callable
        Monotonic time, s.
    """

    def __init__(self, send, *, deadman_timeout_s=0.2, max_speed_mps=0.3,
                 max_wheel_speed_mps=CREATE3_MAX_WHEEL_SPEED_MPS, wheel_base_m=CREATE3_WHEEL_BASE_M,
                 feedback_timeout_s=0.25, stop_speed_tolerance=0.005, auto_resume_safe=False,
                 auto_resume_delay_s=1.0, clock=time.monotonic):
        if not callable(send):
            raise HardwareConfigError("send: must be callable")
        self.deadman_timeout_s = _positive("deadman_timeout_s", deadman_timeout_s)
        self.max_speed_mps = _positive("max_speed_mps", max_speed_mps)
        self.max_wheel_speed_mps = _positive("max_wheel_speed_mps", max_wheel_speed_mps)
        for name in ("max_speed_mps", "max_wheel_speed_mps"):
            if getattr(self, name) > CREATE3_MAX_WHEEL_SPEED_MPS + 1e-9:
                raise HardwareConfigError(f"{name}: the Create 3 drives at most {CREATE3_MAX_WHEEL_SPEED_MPS} m/s, "
                                          f"got {getattr(self, name)}")
        self.wheel_base_m = _positive("wheel_base_m", wheel_base_m)
        self.feedback_timeout_s = _positive("feedback_timeout_s", feedback_timeout_s)
        self.stop_speed_tolerance = _positive("stop_speed_tolerance", stop_speed_tolerance)
        self.auto_resume_delay_s = _positive("auto_resume_delay_s", auto_resume_delay_s)
        if not isinstance(auto_resume_safe, bool):
            raise HardwareConfigError(f"auto_resume_safe: must be a bool, got {auto_resume_safe!r}")
        self.auto_resume_safe = auto_resume_safe
        self._send_fn = send
        self._clock = clock
        self._lock = threading.RLock()
        self._closed = False
        self._odom_t = None
        self._odom = None              # (x, y, theta, v, w)
        self._odom_n = 0
        self._hazard_t = None
        self._hazards = ()
        self._hazard_n = 0
        self._kidnapped = False
        self._docked = None
        self._battery = None
        self._feedback_ok = False
        self._confirmed = False
        self._stop_sent_t = None
        self._last_confirm_s = None
        self._latched = None           # reason string while latched
        self._clear_since = None
        self._last_cmd_t = None
        self._deadman_fired = True
        self._command = (0.0, 0.0)
        self._last_send_t = -math.inf
        self._counts = dict(clamped=0, rejected=0, deadman=0, hazard=0, losses=0, stops=0, resumes=0)

    # ---------------------------------------------------------------- robot -> bridge
    def on_odometry(self, x_m, y_m, theta_rad, v_mps, w_radps):
        """The robot's ``odom`` (pose in its odom frame, body twist)."""
        with self._lock:
            self._odom = (float(x_m), float(y_m), float(theta_rad), float(v_mps), float(w_radps))
            self._odom_t = self._clock()
            self._odom_n += 1
            if not self._feedback_ok:
                self._feedback_ok = True
                self._send_stop_locked()   # after the first odom and after every stall
            elif not self._confirmed and self._is_stopped_locked():
                self._confirmed = True
                self._last_confirm_s = self._odom_t - self._stop_sent_t

    def on_hazards(self, hazards):
        """The robot's ``hazard_detection``: an iterable of :class:`Hazard` (or type ints)."""
        hz = tuple(h if isinstance(h, Hazard) else Hazard(int(h)) for h in hazards)
        with self._lock:
            self._hazards = hz
            self._hazard_t = self._clock()
            self._hazard_n += 1
            self._update_latch_locked()

    def on_kidnap(self, is_kidnapped):
        """The robot's ``kidnap_status``: lifted off the floor."""
        with self._lock:
            self._kidnapped = bool(is_kidnapped)
            self._update_latch_locked()

    def on_dock(self, is_docked):
        """The robot's ``dock_status``."""
        with self._lock:
            self._docked = bool(is_docked)

    # ---------------------------------------------------------------- stack -> robot
    #: Attributes :meth:`reconfigure` may change while the bridge runs.
    RECONFIGURABLE = ("deadman_timeout_s", "max_speed_mps", "max_wheel_speed_mps", "feedback_timeout_s",
                      "stop_speed_tolerance", "auto_resume_safe", "auto_resume_delay_s")

    def reconfigure(self, **changes):
        """Change limits while the bridge runs (validated like the constructor's arguments).

        Raises
        ------
        HardwareConfigError
            An unknown name or an invalid value; nothing is changed then.
        """
        unknown = sorted(set(changes) - set(self.RECONFIGURABLE))
        if unknown:
            raise HardwareConfigError(f"{unknown}: not changeable at run time (only {self.RECONFIGURABLE})")
        new = {}
        for name, value in changes.items():
            if name == "auto_resume_safe":
                if not isinstance(value, bool):
                    raise HardwareConfigError(f"auto_resume_safe: must be a bool, got {value!r}")
                new[name] = value
                continue
            new[name] = _positive(name, value)
            if name in ("max_speed_mps", "max_wheel_speed_mps") and new[name] > CREATE3_MAX_WHEEL_SPEED_MPS + 1e-9:
                raise HardwareConfigError(f"{name}: the Create 3 drives at most {CREATE3_MAX_WHEEL_SPEED_MPS} m/s, "
                                          f"got {value}")
        with self._lock:
            for name, value in new.items():
                setattr(self, name, value)

    def set_velocity(self, v_mps, w_radps):
        """Clamp and forward one velocity command (refused while not ``ok``)."""
        try:
            v, w = float(v_mps), float(w_radps)
        except (TypeError, ValueError):
            v = w = math.nan
        with self._lock:
            self._last_cmd_t = self._clock()
            self._deadman_fired = False
            if not (math.isfinite(v) and math.isfinite(w)):
                self._counts["rejected"] += 1
                self._send_locked(0.0, 0.0)
                return VelocityCommandResult(True, False, 0.0, 0.0, "non-finite command rejected")
            v, w, clamped = self.clamp(v, w)
            if clamped:
                self._counts["clamped"] += 1
            reason = self._refusal_locked()
            if reason is not None:
                return VelocityCommandResult(False, clamped, v, w, reason)
            self._send_locked(v, w)
            return VelocityCommandResult(True, clamped, v, w, None)

    def clamp(self, v, w):
        """(v, w, clamped): forward speed, wheel speeds (keeping the curvature), turn rate."""
        clamped = False
        if abs(v) > self.max_speed_mps:
            v, clamped = math.copysign(self.max_speed_mps, v), True
        half = 0.5 * self.wheel_base_m
        right, left = v + w * half, v - w * half
        peak = max(abs(right), abs(left))
        if peak > self.max_wheel_speed_mps:
            k = self.max_wheel_speed_mps / peak
            right, left, clamped = right * k, left * k, True
        v, w = 0.5 * (right + left), (right - left) / self.wheel_base_m
        if abs(w) > CREATE3_MAX_ANGULAR_RADPS:
            k = CREATE3_MAX_ANGULAR_RADPS / abs(w)
            v, w, clamped = v * k, w * k, True
        return v, w, clamped

    def resume_safe(self):
        """Clear a hazard latch (the Create 2's "back to Safe").

        Raises
        ------
        DeviceStateError
            While the cliff / wheel drop / kidnap is still reported, or without feedback.
        """
        with self._lock:
            if not self._feedback_ok:
                raise DeviceStateError("no odometry from the robot")
            active = self._latching_now_locked()
            if active:
                raise DeviceStateError(f"hazard still reported: {active}")
            if self._latched is not None:
                self._latched = None
                self._counts["resumes"] += 1
            self._send_stop_locked()

    def tick(self):
        """Deadman, feedback loss, automatic resume; call periodically."""
        with self._lock:
            if self._closed:
                return
            now = self._clock()
            if self._feedback_ok and (self._odom_t is None or now - self._odom_t > self.feedback_timeout_s):
                self._feedback_ok = False
                self._confirmed = False
                self._counts["losses"] += 1
                self._send_locked(0.0, 0.0)
            if (not self._deadman_fired and self._last_cmd_t is not None
                    and now - self._last_cmd_t > self.deadman_timeout_s):
                self._deadman_fired = True
                if self._command != (0.0, 0.0):
                    self._counts["deadman"] += 1
                self._send_locked(0.0, 0.0)
            if self._state_locked() in ("hazard", "no feedback", "confirming stop") \
                    and now - self._last_send_t >= ZERO_REPEAT_PERIOD_S:
                self._send_locked(0.0, 0.0)   # the robot subscribes best effort: repeat the stop
            if self._latched is not None and self.auto_resume_safe and self._feedback_ok:
                if self._latching_now_locked():
                    self._clear_since = None
                elif self._clear_since is None:
                    self._clear_since = now
                elif now - self._clear_since >= self.auto_resume_delay_s:
                    self._latched = None
                    self._clear_since = None
                    self._counts["resumes"] += 1
                    self._send_stop_locked()

    def close(self):
        """Send a last zero command; later commands are refused."""
        with self._lock:
            if not self._closed:
                self._send_locked(0.0, 0.0)
                self._closed = True

    # ---------------------------------------------------------------- state
    def odometry(self):
        """The robot's last (x m, y m, theta rad, v m/s, w rad/s), or None."""
        with self._lock:
            return self._odom

    def status(self):
        """A :class:`Create3Status` snapshot."""
        with self._lock:
            now = self._clock()
            hz = self._hazards
            frames = {h.type: [] for h in hz}
            for h in hz:
                frames[h.type].append(h.frame_id)
            bumps = _sides(frames.get(HAZARD_BUMP, []))
            drops = _sides(frames.get(HAZARD_WHEEL_DROP, []))
            cliffs = _cliffs(frames.get(HAZARD_CLIFF, []))
            state = self._state_locked()
            c = self._counts
            return Create3Status(
                state=state, stop_reason="" if state == "ok" else (self._latched or state),
                bumps=bumps, wheel_drops=drops, cliffs=cliffs,
                active_hazards=tuple(sorted({HAZARD_NAMES.get(h.type, f"type {h.type}") for h in hz})),
                kidnapped=self._kidnapped, docked=self._docked,
                odom_age_s=None if self._odom_t is None else now - self._odom_t,
                hazard_age_s=None if self._hazard_t is None else now - self._hazard_t,
                odom_messages=self._odom_n, hazard_messages=self._hazard_n,
                feedback_losses=c["losses"], stop_sequences=c["stops"],
                last_stop_confirm_s=self._last_confirm_s, commands_clamped=c["clamped"],
                commands_rejected=c["rejected"], deadman_stops=c["deadman"], hazard_stops=c["hazard"],
                auto_resumes=c["resumes"], command=self._command)

    # ---------------------------------------------------------------- internals
    def _state_locked(self):
        if self._closed:
            return "closed"
        if self._odom_n == 0:
            return "connecting"
        if self._latched is not None:
            return "hazard"
        if not self._feedback_ok:
            return "no feedback"
        if not self._confirmed:
            return "confirming stop"
        return "ok"

    def _refusal_locked(self):
        state = self._state_locked()
        if state == "ok":
            return None
        if state == "hazard":
            return f"hazard: {self._latched}"
        return state

    def _latching_now_locked(self):
        names = sorted({HAZARD_NAMES[h.type] for h in self._hazards if h.type in LATCHING})
        if self._kidnapped:
            names.append("kidnap")
        return ", ".join(names)

    def _update_latch_locked(self):
        active = self._latching_now_locked()
        if active and self._latched is None:
            self._latched = active
            self._clear_since = None
            self._counts["hazard"] += 1
            self._confirmed = False
            self._send_locked(0.0, 0.0)

    def _is_stopped_locked(self):
        _, _, _, v, w = self._odom
        return abs(v) < self.stop_speed_tolerance and abs(w) < self.stop_speed_tolerance

    def _send_stop_locked(self):
        self._confirmed = False
        self._stop_sent_t = self._clock()
        self._counts["stops"] += 1
        self._send_locked(0.0, 0.0)       # confirmed by the next odometry showing the robot stopped

    def _send_locked(self, v, w):
        if self._closed:
            return
        self._last_send_t = self._clock()
        self._command = (float(v), float(w))
        self._send_fn(float(v), float(w))


def _sides(frame_ids):
    """(left, right) from hazard frame ids: 'left' / 'right' in the name, 'center' (or an
    unknown frame) counts for both sides."""
    left = right = False
    for f in frame_ids:
        f = f.lower()
        is_l, is_r = "left" in f, "right" in f
        if not is_l and not is_r:
            is_l = is_r = True
        left, right = left or is_l, right or is_r
    return left, right


def _cliffs(frame_ids):
    """(left, front_left, front_right, right) from the Create 3's cliff frames
    (cliff_side_left, cliff_front_left, cliff_front_right, cliff_side_right); an unknown
    frame sets all four."""
    out = [False] * 4
    names = ("side_left", "front_left", "front_right", "side_right")
    for f in frame_ids:
        f = f.lower()
        hit = [n in f for n in names]
        if not any(hit):
            hit = [True] * 4
        out = [a or b for a, b in zip(out, hit)]
    return tuple(out)
