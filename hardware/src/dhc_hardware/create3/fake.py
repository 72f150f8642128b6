"""A kinematic model of an iRobot Create 3 as its ROS interface shows it (fake hardware).

No serial protocol: the real robot is driven through ROS topics, so the fake that the
fake world hosts behind ``cmd_vel`` / ``odom`` / ``hazard_detection`` /
``battery_state`` / ``kidnap_status`` / ``dock_status`` is this model plus a thin ROS
node. What it reproduces of the robot (create3_sim's motion_control and the Create 3
documentation):

* differential drive, wheel base 0.233 m, wheel accelerations limited to 0.9 m/s^2;
* the robot-side command timeout: the wheels stop 0.5 s after the last ``cmd_vel``;
* the speed limits with safety_override "none": each wheel at most 0.306 m/s (a
  command beyond it is scaled down keeping the curvature), turn rate at most 1.9 rad/s;
* hazards: bumps, cliffs and wheel drops set by the fake world; while a cliff or a
  wheel drop is detected, or while kidnapped, the motors do not drive (the robot's cliff
  and wheel-drop safety), a bump stops the forward motion (a stand-in for the bump
  reflex, which backs off);
* odometry in the robot's own odom frame (its pose at power-on is the origin);
* a battery draining with time and speed;
* fault injection: ``stall_odom`` (the robot stops publishing odometry: the node asks
  :attr:`FakeCreate3.odom_stalled`), hazards, kidnap.
"""
from __future__ import annotations

import math
import threading
import time

from .base import (CREATE3_MAX_ANGULAR_RADPS, CREATE3_MAX_WHEEL_SPEED_MPS, CREATE3_WHEEL_BASE_M,
                   HAZARD_BUMP, HAZARD_CLIFF, HAZARD_WHEEL_DROP, Hazard)

#: Robot-side cmd_vel timeout of the Create 3 (motion_control's wheels_stop_threshold), s.
CMD_VEL_TIMEOUT_S = 0.5
#: Wheel acceleration limit (motion_control's default wheel_accel_limit), m/s^2.
WHEEL_ACCEL_LIMIT_MPS2 = 0.9
BUMP_FRAMES = ("bump_front_left", "bump_front_right")
CLIFF_FRAMES = ("cliff_side_left", "cliff_front_left", "cliff_front_right", "cliff_side_right")
WHEEL_DROP_FRAMES = ("wheel_drop_left", "wheel_drop_right")


class FakeCreate3:
    """Fake Create 3 (see the module docstring). Thread-safe.

    Parameters
    ----------
    pose : (float, float, float)
        Start pose in the world (x m, y m, yaw rad); also the origin of its odom frame.
    cmd_timeout_s : float
        Robot-side command timeout, s.
    battery_capacity_ah : float
        Ah (the Create 3's Li-ion pack: 1.8 Ah... 2.0 Ah; 2.0 here).
    clock : callable
        Monotonic time, s.
    """

    def __init__(self, pose=(0.0, 0.0, 0.0), *, cmd_timeout_s=CMD_VEL_TIMEOUT_S,
                 wheel_base_m=CREATE3_WHEEL_BASE_M, max_wheel_speed_mps=CREATE3_MAX_WHEEL_SPEED_MPS,
                 accel_limit_mps2=WHEEL_ACCEL_LIMIT_MPS2, battery_capacity_ah=2.0, clock=time.monotonic):
        self._lock = threading.RLock()
        self._clock = clock
        self.cmd_timeout_s = float(cmd_timeout_s)
        self.wheel_base_m = float(wheel_base_m)
        self.max_wheel_speed_mps = float(max_wheel_speed_mps)
        self.accel_limit_mps2 = float(accel_limit_mps2)
        self.battery_capacity_ah = float(battery_capacity_ah)
        self._origin = tuple(float(v) for v in pose)
        self._pose = list(self._origin)
        self._wheels = [0.0, 0.0]        # measured (left, right), m/s
        self._target = (0.0, 0.0)        # commanded (left, right), m/s
        self._cmd_t = None
        self._last_t = clock()
        self._bump = self._cliff = self._wheel_drop = self._kidnapped = False
        self._odom_stalled = False
        self._charge_ah = 0.9 * self.battery_capacity_ah
        self.commands = 0
        self.timeouts = 0

    # ---------------------------------------------------------------- the ROS interface
    def command(self, v_mps, w_radps):
        """One ``cmd_vel`` (ignored if not finite), clamped like the robot's motion control."""
        v, w = float(v_mps), float(w_radps)
        if not (math.isfinite(v) and math.isfinite(w)):
            return
        if abs(w) > CREATE3_MAX_ANGULAR_RADPS:
            w = math.copysign(CREATE3_MAX_ANGULAR_RADPS, w)
        left, right = v - w * self.wheel_base_m / 2.0, v + w * self.wheel_base_m / 2.0
        peak = max(abs(left), abs(right))
        if peak > self.max_wheel_speed_mps:
            k = self.max_wheel_speed_mps / peak
            left, right = left * k, right * k
        with self._lock:
            self.step()
            self._target = (left, right)
            self._cmd_t = self._clock()
            self.commands += 1

    def step(self):
        """Advance the model to the clock's now."""
        with self._lock:
            now = self._clock()
            dt = max(0.0, now - self._last_t)
            self._last_t = now
            if dt == 0.0:
                return
            target = self._target
            if self._cmd_t is not None and now - self._cmd_t > self.cmd_timeout_s and target != (0.0, 0.0):
                self._target = target = (0.0, 0.0)
                self.timeouts += 1
            if self._cliff or self._wheel_drop or self._kidnapped:
                target = (0.0, 0.0)
            elif self._bump:
                v = 0.5 * (target[0] + target[1])
                if v > 0:                                 # no pushing on into the obstacle
                    target = (target[0] - v, target[1] - v)
            dv = self.accel_limit_mps2 * dt
            if self._cliff or self._wheel_drop or self._kidnapped:
                dv = math.inf                             # motors cut
            mean = [0.0, 0.0]                  # each wheel's mean speed over the step (exact for the ramp)
            for i in (0, 1):
                before = self._wheels[i]
                err = target[i] - before
                if abs(err) <= dv:
                    t_reach = 0.0 if math.isinf(dv) else abs(err) / self.accel_limit_mps2
                    self._wheels[i] = target[i]
                    mean[i] = before + err * (1.0 - t_reach / (2.0 * dt))
                else:
                    self._wheels[i] = before + math.copysign(dv, err)
                    mean[i] = before + math.copysign(0.5 * dv, err)
            vl, vr = self._wheels
            v, w = 0.5 * (mean[0] + mean[1]), (mean[1] - mean[0]) / self.wheel_base_m
            x, y, th = self._pose
            if abs(w) < 1e-9:
                x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
            else:
                r = v / w
                x, y = x + r * (math.sin(th + w * dt) - math.sin(th)), y - r * (math.cos(th + w * dt) - math.cos(th))
            th = math.atan2(math.sin(th + w * dt), math.cos(th + w * dt))
            self._pose = [x, y, th]
            current = 0.2 + 0.5 * (abs(vl) + abs(vr))    # A: electronics plus motors
            self._charge_ah = max(0.0, self._charge_ah - current * dt / 3600.0)

    def pose(self):
        """True pose in the world (x m, y m, yaw rad)."""
        with self._lock:
            self.step()
            return tuple(self._pose)

    def odometry(self):
        """(x m, y m, theta rad, v m/s, w rad/s) in the robot's odom frame."""
        with self._lock:
            self.step()
            ox, oy, oth = self._origin
            x, y, th = self._pose
            dx, dy = x - ox, y - oy
            c, s = math.cos(oth), math.sin(oth)
            vl, vr = self._wheels
            return (c * dx + s * dy, -s * dx + c * dy, math.atan2(math.sin(th - oth), math.cos(th - oth)),
                    0.5 * (vl + vr), (vr - vl) / self.wheel_base_m)

    def hazards(self):
        """The detections ``hazard_detection`` would carry now (list of :class:`Hazard`)."""
        with self._lock:
            out = []
            if self._bump:
                out += [Hazard(HAZARD_BUMP, f) for f in BUMP_FRAMES]
            if self._cliff:
                out += [Hazard(HAZARD_CLIFF, f) for f in CLIFF_FRAMES[1:3]]
            if self._wheel_drop:
                out += [Hazard(HAZARD_WHEEL_DROP, f) for f in WHEEL_DROP_FRAMES]
            return out

    def battery(self):
        """(voltage V, current A, charge Ah, capacity Ah, percentage 0..1, temperature C)."""
        with self._lock:
            self.step()
            pct = self._charge_ah / self.battery_capacity_ah
            vl, vr = self._wheels
            return (14.4 + 2.0 * (pct - 0.5), -(0.2 + 0.5 * (abs(vl) + abs(vr))), self._charge_ah,
                    self.battery_capacity_ah, pct, 30.0)

    @property
    def kidnapped(self):
        return self._kidnapped

    @property
    def odom_stalled(self):
        """True while the robot is (made) silent on ``odom``."""
        return self._odom_stalled

    # ---------------------------------------------------------------- fault injection
    def set_bump(self, on):
        with self._lock:
            self.step()
            self._bump = bool(on)

    def set_cliff(self, on):
        with self._lock:
            self.step()
            self._cliff = bool(on)

    def set_wheel_drop(self, on):
        with self._lock:
            self.step()
            self._wheel_drop = bool(on)

    def set_kidnap(self, on):
        with self._lock:
            self.step()
            self._kidnapped = bool(on)

    def stall_odom(self, on):
        """Stop (True) or resume (False) publishing odometry; the robot keeps driving."""
        with self._lock:
            self._odom_stalled = bool(on)
