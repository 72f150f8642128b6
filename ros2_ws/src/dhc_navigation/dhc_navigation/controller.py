"""Waypoint tracking for a differential-drive robot: PID on heading and range, plus a
repulsive potential field around landmarks and other robots (paper §VII).

Pure Python/numpy (no ROS), so it is unit-tested directly and reused by the node.

The commanded heading follows the sum of a unit attraction toward the waypoint and the
repulsion ``k_rep (1/d - 1/d0) / d^2`` of every obstacle closer than its influence
distance ``d0`` (d measured from the obstacle's surface plus the robot radius), plus an
equally strong tangential term turning around the obstacle on the goal's side (so an
obstacle straight on the line to the goal is bypassed instead of trapping the robot). The
heading error drives a PID on the angular rate; the forward speed is a PID on the
remaining distance, scaled by ``max(0, cos(heading error))`` so the robot turns in
place before it drives, and capped at ``max_speed``.
"""
import collections
import dataclasses
import math

import numpy as np


def wrap_angle(a):
    """Wrap an angle to (-pi, pi], rad."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclasses.dataclass
class Pid:
    """A PID with output clamping and integral anti-windup (integral frozen while saturated)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    limit: float = math.inf
    integral: float = 0.0
    previous: float | None = None

    def reset(self):
        self.integral, self.previous = 0.0, None

    def __call__(self, error, dt):
        deriv = 0.0 if self.previous is None or dt <= 0 else (error - self.previous) / dt
        self.previous = error
        trial = self.integral + error * dt
        out = self.kp * error + self.ki * trial + self.kd * deriv
        if abs(out) < self.limit:
            self.integral = trial
        return max(-self.limit, min(self.limit, out))


class SettleTimer:
    """Whether a condition has held *continuously* for a settle time.

    The navigator captures only after the pan servo has been on target for ``settle_s``
    without interruption (measured from the first on-target reading, not from the pan
    command: a slow servo would otherwise be imaged the moment it arrives, while the rig
    may still be moving and the image and the recorded pan angle disagree).

    Parameters
    ----------
    settle_s : float
        Required uninterrupted duration, s (>= 0).
    """

    def __init__(self, settle_s):
        if not settle_s >= 0.0:
            raise ValueError(f"settle_s must be >= 0, got {settle_s!r}")
        self.settle_s = float(settle_s)
        self.since = None

    def reset(self):
        """Forget the current on-target interval (a new goal)."""
        self.since = None

    def update(self, ok, now):
        """Feed one reading; True once ``ok`` has held for ``settle_s`` up to ``now`` (s)."""
        if not ok:
            self.since = None
            return False
        if self.since is None:
            self.since = now
        return now - self.since >= self.settle_s


@dataclasses.dataclass(frozen=True)
class ControllerParams:
    """Tuning of :class:`WaypointController` (SI units)."""

    max_speed: float = 0.20            # m/s
    max_turn_rate: float = 1.5         # rad/s
    position_tolerance: float = 0.02   # m, waypoint reached (paper: within 2 cm)
    heading_kp: float = 2.5
    heading_ki: float = 0.0
    heading_kd: float = 0.05
    speed_kp: float = 1.2
    speed_ki: float = 0.0
    speed_kd: float = 0.0
    robot_radius: float = 0.17         # m, iRobot Create
    repulsion_gain: float = 0.02
    repulsion_distance: float = 0.15   # m of clearance where repulsion starts

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name}: must be a finite non-negative number, got {v!r}")
        if self.max_speed <= 0 or self.position_tolerance <= 0:
            raise ValueError("max_speed and position_tolerance must be positive")


class WaypointController:
    """Drive a unicycle robot to a waypoint while keeping clear of obstacles.

    Parameters
    ----------
    params : ControllerParams
    """

    def __init__(self, params=None):
        self.params = params or ControllerParams()
        p = self.params
        self._heading = Pid(p.heading_kp, p.heading_ki, p.heading_kd, p.max_turn_rate)
        self._speed = Pid(p.speed_kp, p.speed_ki, p.speed_kd, p.max_speed)

    def reset(self):
        """Forget PID state (call when the waypoint changes)."""
        self._heading.reset()
        self._speed.reset()

    def repulsion(self, position, obstacles, goal=None):
        """Repulsive vector at ``position`` from obstacles (plus a tangential term toward ``goal``).

        Parameters
        ----------
        position : array_like, shape ``(2,)``
        obstacles : array_like, shape ``(K, 3)``
            ``[x, y, radius]`` per obstacle, m.

        Returns
        -------
        ndarray, shape ``(2,)``
        """
        obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        if obs.size == 0:
            return np.zeros(2)
        delta = np.asarray(position, dtype=float)[None, :] - obs[:, :2]
        dist = np.linalg.norm(delta, axis=1)
        clearance = np.maximum(dist - obs[:, 2] - self.params.robot_radius, 1e-3)
        d0 = self.params.repulsion_distance
        active = (clearance < d0) & (dist > 1e-9)
        if not np.any(active):
            return np.zeros(2)
        c = clearance[active]
        mag = self.params.repulsion_gain * (1.0 / c - 1.0 / d0) / c ** 2
        away = delta[active] / dist[active, None]
        push = away * mag[:, None]
        if goal is not None:
            # Tangential ("vortex") term: slide around the obstacle on the side of the goal,
            # so that an obstacle straight ahead does not trap the robot in a local minimum.
            to_goal = np.asarray(goal, dtype=float)[:2] - np.asarray(position, dtype=float)[:2]
            tangent = np.stack([-away[:, 1], away[:, 0]], axis=1)
            side = np.sign(tangent @ to_goal)
            side[side == 0] = 1.0
            push = push + tangent * (side * mag)[:, None]
        return push.sum(axis=0)

    def command(self, pose, waypoint, dt, obstacles=()):
        """Velocity command toward ``waypoint``.

        Parameters
        ----------
        pose : (x m, y m, yaw rad)
        waypoint : (x m, y m)
        dt : float
            Control period, s.
        obstacles : array_like, shape ``(K, 3)``
            ``[x, y, radius]``; obstacles the waypoint itself lies in are ignored.

        Returns
        -------
        v : float
            Forward speed, m/s.
        w : float
            Turn rate, rad/s.
        reached : bool
            Whether the waypoint is within ``position_tolerance``.
        """
        x, y, yaw = (float(v) for v in pose)
        goal = np.asarray(waypoint, dtype=float)[:2]
        to_goal = goal - np.array([x, y])
        dist = float(np.linalg.norm(to_goal))
        if dist <= self.params.position_tolerance:
            return 0.0, 0.0, True
        obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        if obs.size:
            keep = np.linalg.norm(obs[:, :2] - goal[None, :], axis=1) > obs[:, 2] + self.params.robot_radius
            obs = obs[keep]
        direction = to_goal / dist + self.repulsion((x, y), obs, goal)
        desired = math.atan2(direction[1], direction[0])
        err = wrap_angle(desired - yaw)
        w = self._heading(err, dt)
        v = self._speed(dist, dt) * max(0.0, math.cos(err)) ** 2
        return float(min(v, self.params.max_speed)), float(w), False


class DistanceCounter:
    """Distance driven, counted only while motion is commanded (no pose noise when standing).

    Feed every position with :meth:`update`; ``moving`` says whether the robot is being
    commanded to move (or was, within the coast time). While moving, the path is summed in
    straight pieces of at least ``step_m`` (so the noise of a 50 Hz motion-capture stream
    does not add up); when the motion ends, the last piece is added once. A standing robot
    adds nothing, however long it stands.

    Parameters
    ----------
    step_m : float
        Shortest piece summed while moving, m (> 0).
    """

    def __init__(self, step_m=0.02):
        if not step_m > 0:
            raise ValueError(f"step_m must be > 0, got {step_m!r}")
        self.step_m = float(step_m)
        self.distance = 0.0
        self._anchor = None
        self._was_moving = False

    def update(self, xy, moving):
        """Add the motion up to position ``xy`` (m, shape ``(2,)``); returns the total, m."""
        # called for every motion-capture pose (50 Hz): plain floats, no array per call
        xy = (float(xy[0]), float(xy[1]))
        if self._anchor is None:
            self._anchor = xy
        step = math.hypot(xy[0] - self._anchor[0], xy[1] - self._anchor[1])
        if moving and step >= self.step_m:
            self.distance += step
            self._anchor = xy
        elif not moving:
            if self._was_moving:
                self.distance += step
            self._anchor = xy
        self._was_moving = bool(moving)
        return self.distance


class PosePredictor:
    """The robot's pose *now*, from the last measured pose and the commands sent since.

    A motion-capture pose arrives some time after its stamp (tens of ms on an idle
    machine, half a second on a loaded one). A heading loop closed on the stale pose
    overshoots and, with enough delay, oscillates in place. The predictor integrates the
    unicycle model over the commands sent since the pose's stamp (each in effect from the
    time it was sent), which removes that delay from the loop.

    Parameters
    ----------
    max_age_s : float
        A pose older than this (s) is not extrapolated: :meth:`predict` returns None.
    """

    def __init__(self, max_age_s=1.0):
        if not max_age_s > 0:
            raise ValueError(f"max_age_s must be > 0, got {max_age_s!r}")
        self.max_age_s = float(max_age_s)
        self._commands = collections.deque()      # (t s, v m/s, w rad/s), time order
        self._pose = None                          # (t s, x, y, yaw)

    def command(self, t, v, w):
        """Record a command sent at time ``t`` (s)."""
        self._commands.append((float(t), float(v), float(w)))
        while len(self._commands) > 1 and self._commands[1][0] < t - 2 * self.max_age_s:
            self._commands.popleft()

    def measured(self, t, pose):
        """A measured ``pose`` (x m, y m, yaw rad) stamped ``t`` (s); older ones are ignored."""
        if self._pose is None or t >= self._pose[0]:
            self._pose = (float(t), *(float(v) for v in pose))

    def age(self, now):
        """Seconds since the stamp of the last measured pose (inf without one)."""
        return math.inf if self._pose is None else now - self._pose[0]

    def predict(self, now):
        """``(x, y, yaw)`` at time ``now`` (s), or None if no pose or it is too old."""
        if self._pose is None or self.age(now) > self.max_age_s:
            return None
        t, x, y, th = self._pose
        if now <= t:
            return x, y, th
        cmds = list(self._commands)
        v = w = 0.0
        for tc, vc, wc in cmds:                    # the command in effect at the stamp
            if tc <= t:
                v, w = vc, wc
        edges = [tc for tc, _, _ in cmds if t < tc < now] + [now]
        upcoming = [(tc, vc, wc) for tc, vc, wc in cmds if t < tc < now]
        k = 0
        for end in edges:
            dt = end - t
            if abs(w) > 1e-9:
                x += v / w * (math.sin(th + w * dt) - math.sin(th))
                y -= v / w * (math.cos(th + w * dt) - math.cos(th))
            else:
                x += v * dt * math.cos(th)
                y += v * dt * math.sin(th)
            th = wrap_angle(th + w * dt)
            t = end
            if k < len(upcoming):
                _, v, w = upcoming[k]
                k += 1
        return x, y, th
