"""Device model of a Create for the simulator: OI state machine, kinematics, sensors.

Pure and clock-free: :meth:`CreateModel.handle` takes decoded commands and returns
reply bytes, :meth:`CreateModel.step` advances physics by ``dt``. The threaded pty
front end is :class:`dhc_hardware.create.simulator.CreateSimulator`.

What is modelled (and what is a modelling choice, not the spec):

* Modes Off / Passive / Safe / Full. Off answers only Start (and Reset on Create 2);
  Start -> Passive; Safe (131, or Control 130) and Full from Passive/Safe/Full;
  Stop (173, Create 2) -> Off, streams end, wheels stop; Reset (7, Create 2) -> Off,
  encoders and distance/angle cleared, an ASCII boot banner is sent (its text is
  ours, not iRobot's). The Create 1 model has no Stop/Reset.
* Drive (137) / Drive Direct (145) honoured only in Safe and Full, clamped to
  +-500 mm/s; radius specials 0x7FFF / 0x8000 straight, -1 / +1 spin CW / CCW.
  Radius 0 is treated as straight (undefined in the spec).
* Wheel speed response (``speed_model="quantized"``, default): |v| <= 10 mm/s does
  not move; above that the wheel runs at the top of its 28.5 mm/s band:
  ``11 + 28.5 * (floor((|v| - 11) / 28.5) + 1)`` capped at 500 (39.5, 68, 96.5 ...).
  This is an empirical observation on a Create 2 (hobbyist measurement), not in
  the OI spec. ``speed_model="exact"`` uses the commanded speeds. Speed changes are
  instantaneous (no acceleration ramp).
* Safe-mode fall-back to Passive (wheels stop): any wheel drop; a cliff while
  moving forward or turning with a radius below the robot radius (0.17 m). Full
  mode never falls back. Bumps are only reported. The charger is not modelled.
* Encoders (Create 2): cumulative counts of the true wheel travel, floor()-ed and
  wrapped to int16; they follow the direction of motion.
* Distance / angle: accumulated since the last report; each report returns the
  integer part (truncated toward zero). Distance keeps the remainder. Angle: the
  Create 1 resets it at every read (the fraction is lost: at a 15 ms stream period a
  turn slower than ~67 deg/s reads as no turn, as reported against libcreate /
  create_robot #28); the Create 2 model keeps the remainder (its driver uses the
  encoders). ``angle_keeps_remainder`` overrides the model default.
* Battery: charge drains by the modelled current (idle 150 mA + 0.6 mA per mm/s of
  wheel speed); voltage falls linearly with charge.
* Stream frames larger than the 15 ms bandwidth of the current baud are truncated
  (the spec says such a stream "will eventually become corrupted").
"""
from __future__ import annotations

import math

from dhc_hardware.create import protocol
from dhc_hardware.create.odometry import MM_PER_COUNT, WHEEL_BASE_M, wrap_angle
from dhc_hardware.create.packets import CREATE1, CREATE2, STREAM_HEADER, OIMode, checksum, \
    packet_table, validate_model
from dhc_hardware.errors import HardwareConfigError

ROBOT_RADIUS_M = 0.17
BOOT_BANNER = b"bl-start\r\ndhc-create-sim: simulated Open Interface\r\n"
_SPEED_MODELS = ("quantized", "exact")
_OP = protocol.Opcode


def quantize_wheel_speed(v_mm_s, model="quantized"):
    """Wheel speed (mm/s) the simulated robot really runs at for a command ``v_mm_s``."""
    v = max(-500.0, min(500.0, float(v_mm_s)))
    if model == "exact":
        return v
    a = abs(v)
    if a <= 10.0:
        return 0.0
    level = min(500.0, 11.0 + 28.5 * (math.floor((a - 11.0) / 28.5) + 1))
    return math.copysign(level, v)


class CreateModel:
    """State of one simulated Create.

    Parameters
    ----------
    model : str
        ``"create2"`` or ``"create1"``.
    speed_model : str
        ``"quantized"`` (default) or ``"exact"``.
    pose : tuple of 3 float
        Initial ground-truth pose (x m, y m, theta rad).
    battery_capacity_mah, battery_charge_mah : float
        Battery capacity and initial charge.
    angle_keeps_remainder : bool, optional
        Angle (20) reports keep the fraction for the next report (default: Create 2
        yes, Create 1 no -- truncated and reset like the real robot).
    """

    def __init__(self, model=CREATE2, speed_model="quantized", pose=(0.0, 0.0, 0.0),
                 battery_capacity_mah=2696.0, battery_charge_mah=2500.0,
                 angle_keeps_remainder=None):
        self.model = validate_model(model)
        if angle_keeps_remainder is None:
            angle_keeps_remainder = model == CREATE2
        self.angle_keeps_remainder = bool(angle_keeps_remainder)
        if speed_model not in _SPEED_MODELS:
            raise HardwareConfigError(f"speed_model: {speed_model!r} not in {_SPEED_MODELS}")
        if not 0 < battery_capacity_mah <= 65535 or not 0 <= battery_charge_mah <= battery_capacity_mah:
            raise HardwareConfigError("battery_charge_mah: must be in [0, battery_capacity_mah]")
        self.table = packet_table(model)
        self.speed_model = speed_model
        self.wheel_base_m = WHEEL_BASE_M[model]
        self.mode = OIMode.OFF
        self.baud = protocol.DEFAULT_BAUD[model]
        self.x, self.y, self.theta = (float(v) for v in pose)
        self.capacity_mah = float(battery_capacity_mah)
        self.charge_mah = float(battery_charge_mah)
        self.current_ma = -150.0
        self.bump_left = self.bump_right = False
        self.drop_left = self.drop_right = self.drop_caster = False
        self.cliffs = [False, False, False, False]
        self.passive_reason = None
        self.stream_ids = ()
        self.stream_paused = False
        self.overflowed_frames = 0
        self.ignored_commands = 0
        self._clear_motion()
        self._enc_left = self._enc_right = 0.0
        self._dist_acc = self._angle_acc = 0.0

    # ------------------------------------------------------------------ commands
    def _clear_motion(self):
        self.req_left = self.req_right = 0
        self.req_velocity = self.req_radius = 0
        self.left_mm_s = self.right_mm_s = 0.0

    def _set_wheels(self, right, left):
        self.req_right = int(max(-500, min(500, right)))
        self.req_left = int(max(-500, min(500, left)))
        self.right_mm_s = quantize_wheel_speed(self.req_right, self.speed_model)
        self.left_mm_s = quantize_wheel_speed(self.req_left, self.speed_model)

    def handle(self, cmd):
        """Apply one :class:`~dhc_hardware.create.protocol.Command`; return reply bytes."""
        op, data = cmd.opcode, cmd.data
        create2 = self.model == CREATE2
        if op == _OP.RESET and create2:
            self.mode = OIMode.OFF
            self.stream_ids = ()
            self._clear_motion()
            self._enc_left = self._enc_right = 0.0
            self._dist_acc = self._angle_acc = 0.0
            self.baud = protocol.DEFAULT_BAUD[self.model]
            return BOOT_BANNER
        if op == _OP.START:
            self.mode = OIMode.PASSIVE
            self._clear_motion()
            return b""
        if self.mode == OIMode.OFF:
            self.ignored_commands += 1
            return b""
        if op in (_OP.SAFE, _OP.CONTROL):
            self.mode = OIMode.SAFE
            self.passive_reason = None
        elif op == _OP.FULL:
            self.mode = OIMode.FULL
            self.passive_reason = None
        elif op == _OP.STOP and create2:
            self.mode = OIMode.OFF
            self.stream_ids = ()
            self._clear_motion()
        elif op == _OP.BAUD:
            if data[0] < len(protocol.BAUD_RATES):
                self.baud = protocol.BAUD_RATES[data[0]]
        elif op in (_OP.DRIVE, _OP.DRIVE_DIRECT):
            if self.mode not in (OIMode.SAFE, OIMode.FULL):
                self.ignored_commands += 1
                return b""
            a = int.from_bytes(data[0:2], "big", signed=True)
            b = int.from_bytes(data[2:4], "big", signed=True)
            if op == _OP.DRIVE_DIRECT:
                self._set_wheels(a, b)
                self.req_velocity, self.req_radius = 0, 0
            else:
                self._drive(max(-500, min(500, a)), b)
        elif op == _OP.SENSORS:
            return self._reply((data[0],))
        elif op == _OP.QUERY_LIST:
            return self._reply(tuple(data[1:]))
        elif op == _OP.STREAM:
            ids = tuple(data[1:])
            if all(self.table.is_valid(p) for p in ids):
                self.stream_ids = ids
                self.stream_paused = False
            else:
                self.ignored_commands += 1
        elif op == _OP.PAUSE_RESUME_STREAM:
            if data[0] in (0, 1):
                self.stream_paused = data[0] == 0
        else:
            self.ignored_commands += 1
        return b""

    def _drive(self, v, radius):
        half = self.wheel_base_m * 500.0
        if radius in (protocol.RADIUS_STRAIGHT, protocol.RADIUS_STRAIGHT_ALT, 0) or abs(radius) > 2000:
            right = left = v
        elif radius == protocol.RADIUS_TURN_CW:
            right, left = -v, v
        elif radius == protocol.RADIUS_TURN_CCW:
            right, left = v, -v
        else:
            right = v * (radius + half) / radius
            left = v * (radius - half) / radius
        self._set_wheels(round(right), round(left))
        self.req_velocity, self.req_radius = v, radius

    def _reply(self, ids):
        if not ids or not all(self.table.is_valid(p) for p in ids):
            self.ignored_commands += 1
            return b""
        values = self.sensor_values(ids)
        return b"".join(self.table.encode(p, values) for p in ids)

    # ------------------------------------------------------------------ physics
    def step(self, dt):
        """Advance the kinematics, encoders, battery and safety logic by ``dt`` seconds."""
        if dt <= 0:
            return
        if self.mode == OIMode.SAFE:
            reason = self._safety_reason()
            if reason:
                self.mode = OIMode.PASSIVE
                self.passive_reason = reason
                self._clear_motion()
        vl, vr = self.left_mm_s * 1e-3, self.right_mm_s * 1e-3
        v = 0.5 * (vl + vr)
        w = (vr - vl) / self.wheel_base_m
        th = self.theta
        if abs(w) < 1e-12:
            self.x += v * math.cos(th) * dt
            self.y += v * math.sin(th) * dt
        else:
            th2 = th + w * dt
            self.x += v / w * (math.sin(th2) - math.sin(th))
            self.y -= v / w * (math.cos(th2) - math.cos(th))
            self.theta = wrap_angle(th2)
        dl_mm, dr_mm = self.left_mm_s * dt, self.right_mm_s * dt
        self._enc_left += dl_mm / MM_PER_COUNT
        self._enc_right += dr_mm / MM_PER_COUNT
        self._dist_acc += 0.5 * (dl_mm + dr_mm)
        self._angle_acc += math.degrees((dr_mm - dl_mm) * 1e-3 / self.wheel_base_m)
        if self.mode == OIMode.OFF:
            self.current_ma = -20.0
        else:
            self.current_ma = -(150.0 + 0.6 * (abs(self.left_mm_s) + abs(self.right_mm_s)))
        self.charge_mah = max(0.0, self.charge_mah + self.current_ma * dt / 3600.0)

    def _safety_reason(self):
        if self.drop_left or self.drop_right or self.drop_caster:
            return "wheel drop"
        if any(self.cliffs):
            v = 0.5 * (self.left_mm_s + self.right_mm_s)
            dv = self.right_mm_s - self.left_mm_s
            small_radius = dv != 0 and abs(v / dv) * self.wheel_base_m < ROBOT_RADIUS_M
            if v > 0 or small_radius:
                return "cliff"
        return None

    # ------------------------------------------------------------------ sensors
    def _take(self, name):
        acc = self._dist_acc if name == "d" else self._angle_acc
        value = max(-32768, min(32767, int(acc)))
        if name == "d":
            self._dist_acc -= value
        elif self.angle_keeps_remainder:
            self._angle_acc -= value
        else:
            self._angle_acc = 0.0
        return value

    def encoder_counts(self):
        """(left, right) encoder counts as reported (int16, wrapped)."""
        return tuple(((math.floor(c) + 0x8000) & 0xFFFF) - 0x8000
                     for c in (self._enc_left, self._enc_right))

    def sensor_values(self, ids):
        """Values of every single packet carried by ``ids`` (reads 19/20 if included)."""
        singles = {m for p in ids for m in self.table.expand(p)}
        bits = (self.bump_right | self.bump_left << 1 | self.drop_right << 2 | self.drop_left << 3)
        if self.model == CREATE1:
            bits |= self.drop_caster << 4
        frac = self.charge_mah / self.capacity_mah
        left_enc, right_enc = self.encoder_counts()
        values = {m: 0 for m in singles}
        values.update({7: bits, 9: int(self.cliffs[0]), 10: int(self.cliffs[1]),
                       11: int(self.cliffs[2]), 12: int(self.cliffs[3]),
                       21: 0, 22: int(13000 + 3000 * frac + 0.5 * self.current_ma),
                       23: int(self.current_ma), 24: 25, 25: int(self.charge_mah),
                       26: int(self.capacity_mah), 35: int(self.mode),
                       38: len(self.stream_ids), 39: self.req_velocity,
                       40: max(-32768, min(32767, self.req_radius)),
                       41: self.req_right, 42: self.req_left})
        for i, pid in enumerate((28, 29, 30, 31)):
            values[pid] = 40 if self.cliffs[i] else 2400
        if self.model == CREATE2:
            values.update({43: left_enc, 44: right_enc, 54: int(abs(self.left_mm_s) * 0.4),
                           55: int(abs(self.right_mm_s) * 0.4),
                           58: int(self.left_mm_s + self.right_mm_s > 0)})
        if 19 in singles:
            values[19] = self._take("d")
        if 20 in singles:
            values[20] = self._take("a")
        return {k: v for k, v in values.items() if k in singles}

    def stream_frame(self):
        """The next stream frame (bytes), or None if no stream is due to be sent.

        A frame larger than the current baud's 15 ms bandwidth is truncated.
        """
        if not self.stream_ids or self.stream_paused or self.mode == OIMode.OFF:
            return None
        values = self.sensor_values(self.stream_ids)
        body = bytearray()
        for pid in self.stream_ids:
            body.append(pid)
            body += self.table.encode(pid, values)
        frame = bytearray((STREAM_HEADER, len(body) & 0xFF)) + body
        frame.append(checksum(frame))
        limit = protocol.stream_bandwidth_bytes(self.baud)
        if len(frame) > limit:
            self.overflowed_frames += 1
            del frame[limit:]
        return bytes(frame)
