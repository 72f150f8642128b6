"""Wheel odometry of the iRobot Create (REP 103: x forward, y left, theta CCW, SI units).

* Create 2: from the cumulative int16 encoder counts (packets 43 left, 44 right),
  deltas taken modulo 2**16 so roll-over is transparent;
  ``mm = counts * pi * 72.0 / 508.8``, wheel base 235 mm.
* Create 1: from the distance (19, mm) and angle (20, degrees, CCW positive)
  packets, which are increments since the previous report; wheel base 258 mm.

Pose integration uses the mid-point heading of each increment. The covariance is
propagated with the usual differential-drive error model: each wheel's travel
``d`` has variance ``k * |d|`` (``k`` = ``wheel_variance_m`` in m^2 per m).
"""
from __future__ import annotations

import collections
import dataclasses
import math

from dhc_hardware.errors import HardwareConfigError

COUNTS_PER_REV = 508.8
WHEEL_DIAMETER_MM = 72.0
MM_PER_COUNT = math.pi * WHEEL_DIAMETER_MM / COUNTS_PER_REV
"""Create 2 wheel travel per encoder count, about 0.4446 mm."""
WHEEL_BASE_M = {"create2": 0.235, "create1": 0.258}
_UNOBSERVED_VARIANCE = 1e6


def wrap_angle(theta):
    """Wrap an angle in radians to [-pi, pi)."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


def encoder_delta(new, old):
    """Signed difference of two int16 (or uint16) encoder readings, roll-over safe."""
    return ((new - old + 0x8000) & 0xFFFF) - 0x8000


@dataclasses.dataclass(frozen=True)
class OdometryEstimate:
    """Pose and twist of base_link in the odom frame.

    Attributes
    ----------
    x_m, y_m, theta_rad : float
        Pose (m, m, rad in [-pi, pi)).
    v_mps, w_radps : float
        Forward and yaw velocity (m/s, rad/s) over the last ``velocity_window_s``.
    stamp_s : float
        Time of the last increment (driver clock, s).
    distance_m : float
        Total path length travelled (m, always increasing).
    pose_covariance : tuple of 9 float
        Row-major 3x3 covariance of (x, y, theta) in m^2, m*rad, rad^2.
    twist_covariance : tuple of 4 float
        Row-major 2x2 covariance of (v, w).
    updates : int
        Number of increments integrated.
    """

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_mps: float = 0.0
    w_radps: float = 0.0
    stamp_s: float = 0.0
    distance_m: float = 0.0
    pose_covariance: tuple = (0.0,) * 9
    twist_covariance: tuple = (0.0,) * 4
    updates: int = 0

    def pose_covariance_6x6(self):
        """36 floats, row-major, order (x, y, z, roll, pitch, yaw) as in nav_msgs/Odometry.

        z, roll and pitch are not observed: their variance is 1e6.
        """
        c = self.pose_covariance
        out = [0.0] * 36
        idx = (0, 1, 5)
        for a in range(3):
            for b in range(3):
                out[idx[a] * 6 + idx[b]] = c[3 * a + b]
        for k in (2, 3, 4):
            out[k * 6 + k] = _UNOBSERVED_VARIANCE
        return tuple(out)

    def twist_covariance_6x6(self):
        """36 floats, (vx, vy, vz, wx, wy, wz); vy is 0 by the non-holonomic constraint."""
        c = self.twist_covariance
        out = [0.0] * 36
        out[0], out[5], out[30], out[35] = c[0], c[1], c[2], c[3]
        out[7] = 1e-9
        for k in (2, 3, 4):
            out[k * 6 + k] = _UNOBSERVED_VARIANCE
        return tuple(out)


class DiffDriveOdometry:
    """Integrates wheel travel increments into an :class:`OdometryEstimate`.

    Parameters
    ----------
    wheel_base_m : float
        Distance between the wheel contact points (m).
    wheel_variance_m : float
        Variance of a wheel's travel per metre travelled (m^2/m).
    velocity_window_s : float
        Time span over which velocities are differenced (s).
    """

    def __init__(self, wheel_base_m, wheel_variance_m=1e-4, velocity_window_s=0.1):
        for name, value in (("wheel_base_m", wheel_base_m), ("wheel_variance_m", wheel_variance_m),
                            ("velocity_window_s", velocity_window_s)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise HardwareConfigError(f"{name}: must be a finite number > 0, got {value!r}")
        self.wheel_base_m = float(wheel_base_m)
        self._k = float(wheel_variance_m)
        self._window = float(velocity_window_s)
        self._x = self._y = self._theta = self._dist = 0.0
        self._cov = [0.0] * 9
        self._history = collections.deque()
        self._path_center = 0.0
        self._path_heading = 0.0
        self._stamp = 0.0
        self._updates = 0
        self._estimate = OdometryEstimate()

    def reset(self, x_m=0.0, y_m=0.0, theta_rad=0.0):
        """Set the pose (covariance and velocity history cleared)."""
        self._x, self._y, self._theta = float(x_m), float(y_m), wrap_angle(float(theta_rad))
        self._cov = [0.0] * 9
        self._history.clear()
        self._estimate = self._snapshot(0.0, 0.0, (0.0,) * 4)

    def estimate(self):
        """The current :class:`OdometryEstimate`."""
        return self._estimate

    def integrate(self, d_left_m, d_right_m, stamp_s):
        """Add one increment of wheel travel (m) received at ``stamp_s`` (s)."""
        b = self.wheel_base_m
        ds = 0.5 * (d_left_m + d_right_m)
        dth = (d_right_m - d_left_m) / b
        thm = self._theta + 0.5 * dth
        c, s = math.cos(thm), math.sin(thm)
        self._propagate_covariance(ds, c, s, abs(d_right_m), abs(d_left_m))
        self._x += ds * c
        self._y += ds * s
        self._theta = wrap_angle(self._theta + dth)
        self._dist += abs(ds)
        self._path_center += ds
        self._path_heading += dth
        self._stamp = float(stamp_s)
        self._updates += 1
        hist = self._history
        hist.append((self._stamp, self._path_center, self._path_heading, abs(d_left_m),
                     abs(d_right_m)))
        while len(hist) > 2 and self._stamp - hist[1][0] >= self._window:
            hist.popleft()
        v = w = 0.0
        twist = (0.0,) * 4
        span = self._stamp - hist[0][0]
        if span > 1e-3:
            v = (self._path_center - hist[0][1]) / span
            w = (self._path_heading - hist[0][2]) / span
            travel = sum(h[3] + h[4] for h in list(hist)[1:])
            var_v = self._k * travel / 4.0 / span ** 2
            var_w = self._k * travel / b ** 2 / span ** 2
            twist = (var_v, 0.0, 0.0, var_w)
        self._estimate = self._snapshot(v, w, twist)
        return self._estimate

    def _snapshot(self, v, w, twist):
        return OdometryEstimate(self._x, self._y, self._theta, v, w, self._stamp, self._dist,
                                tuple(self._cov), twist, self._updates)

    def _propagate_covariance(self, ds, c, s, a_r, a_l):
        b = self.wheel_base_m
        P = self._cov
        # F_p = [[1, 0, -ds s], [0, 1, ds c], [0, 0, 1]]
        fx, fy = -ds * s, ds * c
        # F_p P F_p^T
        p00 = P[0] + fx * (P[2] + P[6]) + fx * fx * P[8]
        p01 = P[1] + fx * P[7] + fy * P[2] + fx * fy * P[8]
        p02 = P[2] + fx * P[8]
        p11 = P[4] + fy * (P[5] + P[7]) + fy * fy * P[8]
        p12 = P[5] + fy * P[8]
        p22 = P[8]
        # F_rl (columns right, left) diag(k|dr|, k|dl|) F_rl^T
        h = ds / (2.0 * b)
        jr = (0.5 * c - h * s, 0.5 * s + h * c, 1.0 / b)
        jl = (0.5 * c + h * s, 0.5 * s - h * c, -1.0 / b)
        qr, ql = self._k * a_r, self._k * a_l
        q = [[qr * jr[i] * jr[j] + ql * jl[i] * jl[j] for j in range(3)] for i in range(3)]
        p00 += q[0][0]
        p01 += q[0][1]
        p02 += q[0][2]
        p11 += q[1][1]
        p12 += q[1][2]
        p22 += q[2][2]
        self._cov = [p00, p01, p02, p01, p11, p12, p02, p12, p22]


class EncoderOdometry(DiffDriveOdometry):
    """Create 2 odometry from cumulative int16 encoder counts.

    The first reading (and the first after :meth:`relatch`) only sets the reference.
    """

    def __init__(self, wheel_base_m=WHEEL_BASE_M["create2"], mm_per_count=MM_PER_COUNT, **kw):
        super().__init__(wheel_base_m, **kw)
        if not math.isfinite(mm_per_count) or mm_per_count <= 0:
            raise HardwareConfigError(f"mm_per_count: must be > 0, got {mm_per_count!r}")
        self.mm_per_count = float(mm_per_count)
        self._last = None

    MAX_WHEEL_SPEED_M_S = 0.5
    """Fastest wheel travel the OI commands (500 mm/s): bounds a plausible encoder step."""

    def relatch(self):
        """Forget the reference counts (the robot may have rebooted)."""
        self._last = None

    def update(self, left_counts, right_counts, stamp_s, check_plausible=False):
        """Integrate a new pair of encoder readings; returns the estimate.

        With ``check_plausible`` (after a gap in the stream: the robot may or may not
        have rebooted) a step larger than the wheels can travel at 500 mm/s since the
        previous reading (plus 20 counts) re-latches instead of being integrated.
        """
        if self._last is not None and check_plausible:
            gap = max(0.0, float(stamp_s) - self._stamp)
            limit = self.MAX_WHEEL_SPEED_M_S * 1.2 * gap * 1e3 / self.mm_per_count + 20
            if max(abs(encoder_delta(left_counts, self._last[0])),
                   abs(encoder_delta(right_counts, self._last[1]))) > limit:
                self._last = None
        if self._last is None:
            self._last = (left_counts, right_counts)
            self._stamp = float(stamp_s)
            self._history.clear()
            return self._estimate
        dl = encoder_delta(left_counts, self._last[0]) * self.mm_per_count * 1e-3
        dr = encoder_delta(right_counts, self._last[1]) * self.mm_per_count * 1e-3
        self._last = (left_counts, right_counts)
        return self.integrate(dl, dr, stamp_s)


class DistanceAngleOdometry(DiffDriveOdometry):
    """Create 1 odometry from distance (mm) and angle (deg, CCW +) increments."""

    def __init__(self, wheel_base_m=WHEEL_BASE_M["create1"], **kw):
        super().__init__(wheel_base_m, **kw)

    def update(self, distance_mm, angle_deg, stamp_s):
        """Integrate one (distance, angle) increment; returns the estimate."""
        ds = distance_mm * 1e-3
        dth = math.radians(angle_deg)
        half = 0.5 * dth * self.wheel_base_m
        return self.integrate(ds - half, ds + half, stamp_s)


def truncated_angle_bounds_deg(reading_deg):
    """Interval (deg) of true turns that a Create 1 angle reading can come from.

    The Create 1 reports whole degrees, the fraction truncated toward zero (as the
    simulator models it; unverified against a real robot): a reading ``n > 0`` means
    ``[n, n + 1)``, ``n < 0`` means ``(n - 1, n]``, ``0`` means ``(-1, 1)``.
    """
    n = int(reading_deg)
    if n > 0:
        return float(n), n + 1.0
    if n < 0:
        return n - 1.0, float(n)
    return -1.0, 1.0


class Create1HeadingOdometry(DiffDriveOdometry):
    """Create 1 odometry that survives the angle packet's truncate-and-reset.

    The Create 1 reports angle (20) in whole degrees since the previous read and drops
    the fraction at every read: read every 15 ms, turns slower than ~67 deg/s are
    lost entirely. This estimator is fed every stream frame:

    * distance (19, mm) from every frame;
    * heading between angle reads predicted from the requested wheel velocities
      (41 right, 42 left, mm/s; the command in effect during the interval) times a
      gain, the actual / requested turn rate (starts at 1, kept within [0.5, 2]).
      Every read of at least ``MIN_LEARN_DEG`` over which the request stayed the same
      gives the range of gains that would have predicted a turn inside the read's
      truncation interval; the ranges of successive reads of one request are
      intersected (restarted when the request changes or they stop overlapping) and
      the gain is the middle of the intersection (reads of varying length narrow it;
      the driver varies its read period for that). No turn is predicted outside
      Safe / Full mode;
    * at an angle read (the driver reads it rarely, ``angle_read_period_s``), the
      heading change since the previous read is set to the prediction (re-made with
      the gain just learned) if it lies in the interval the truncated reading allows
      (:func:`truncated_angle_bounds_deg`), else to the middle of that interval: the
      error per read is below 1 deg (0.5 deg when the prediction missed the interval,
      1 deg for a reading of 0) whatever the prediction, and near 0 once the gain is
      learned. The position since the previous read is re-integrated with the
      corrected heading.

    The first read after :meth:`relatch` only sets the reference (the robot's
    accumulator holds an unknown turn from before).
    """

    GAIN_LIMITS = (0.5, 2.0)
    MIN_LEARN_DEG = 3
    """Reads of fewer degrees do not update the gain (truncation dominates)."""
    MAX_DT_S = 0.1
    """Longer gaps between frames predict nothing (the command in effect is unknown)."""
    MAX_PATH = 2000
    """Frames kept between reads to re-integrate the position after a correction."""

    def __init__(self, wheel_base_m=WHEEL_BASE_M["create1"], **kw):
        super().__init__(wheel_base_m, **kw)
        self.gain = 1.0
        self._gain_set = None         # feasible gains (lo, hi) for the request _gain_key
        self._gain_key = None
        self._steady = True           # the request has not changed since the last read
        self._path = []               # (ds m, heading used rad, predicted turn so far rad)
        self._pred_since_read = 0.0   # rad, applied since the last read (gain included)
        self._raw_since_read = 0.0    # rad, requested-velocity prediction without the gain
        self._last_req = None
        self._last_stamp = None
        self._need_reference = True
        self.reads = 0

    def relatch(self):
        """The robot may have rebooted or been read by someone else: the next angle
        read only sets the reference."""
        self._need_reference = True
        self._last_req = None
        self._last_stamp = None
        self._path.clear()

    def update(self, distance_mm, right_mm_s, left_mm_s, angle_deg, stamp_s, driving=True):
        """Integrate one frame.

        Parameters
        ----------
        distance_mm : int
            Packet 19 of the frame.
        right_mm_s, left_mm_s : int
            Packets 41 / 42 of the frame (the command now in effect).
        angle_deg : int or None
            Packet 20 if the frame carries it (an angle read), else None.
        stamp_s : float
            Arrival time of the frame (s).
        driving : bool
            The OI is in Safe or Full mode (Passive / Off do not drive).
        """
        b = self.wheel_base_m
        raw = 0.0
        if self._last_stamp is not None and self._last_req is not None:
            dt = float(stamp_s) - self._last_stamp
            if 0.0 < dt <= self.MAX_DT_S:
                r, lft = self._last_req
                raw = (r - lft) * 1e-3 / b * dt
        self._last_stamp = float(stamp_s)
        req = (right_mm_s, left_mm_s) if driving else (0, 0)
        if req != self._last_req:
            self._steady = False
        key = self._last_req
        self._last_req = req
        pred = self.gain * raw
        self._raw_since_read += raw
        self._pred_since_read += pred
        dth = pred
        if angle_deg is not None:
            if self._need_reference:
                self._need_reference = False
            else:
                self.reads += 1
                lo, hi = (math.radians(v) for v in truncated_angle_bounds_deg(angle_deg))
                estimate = self._pred_since_read
                if self._steady and self._learn(angle_deg, lo, hi, key):
                    estimate = self.gain * self._raw_since_read  # re-predicted, new gain
                # inside the interval: the prediction; outside, it is evidently off (a
                # changing request, a gain not learned yet): the interval's middle
                measured = estimate if lo <= estimate <= hi else 0.5 * (lo + hi)
                correction = measured - self._pred_since_read
                self._reintegrate(correction, self._pred_since_read - pred)
                dth += correction
            self._pred_since_read = self._raw_since_read = 0.0
            self._steady = True
            self._path.clear()
        ds = distance_mm * 1e-3
        half = 0.5 * dth * b
        theta_before = self._theta
        estimate = self.integrate(ds - half, ds + half, stamp_s)
        if angle_deg is None and ds and len(self._path) < self.MAX_PATH:
            self._path.append((ds, theta_before + 0.5 * dth, self._pred_since_read - 0.5 * pred))
        return estimate

    def _reintegrate(self, correction, predicted):
        """Move the position as if the heading since the last read had been corrected
        gradually (in proportion to the predicted turn, or to time when none was
        predicted), not all at once at the read."""
        if not self._path or correction == 0.0:
            return
        n = len(self._path)
        dx = dy = 0.0
        for k, (ds, theta, cum) in enumerate(self._path):
            frac = cum / predicted if abs(predicted) > 1e-9 else (k + 0.5) / n
            theta2 = theta + correction * frac
            dx += ds * (math.cos(theta2) - math.cos(theta))
            dy += ds * (math.sin(theta2) - math.sin(theta))
        self._x += dx
        self._y += dy

    def _learn(self, angle_deg, lo_rad, hi_rad, key):
        raw = self._raw_since_read
        if abs(angle_deg) < self.MIN_LEARN_DEG or raw == 0.0 or (raw > 0) != (angle_deg > 0):
            return False
        g_lo, g_hi = sorted((lo_rad / raw, hi_rad / raw))  # gains consistent with this read
        old = self._gain_set
        if key != self._gain_key or old is None or g_lo > old[1] or g_hi < old[0]:
            self._gain_set = (g_lo, g_hi)
        else:
            self._gain_set = (max(old[0], g_lo), min(old[1], g_hi))
        self._gain_key = key
        lo, hi = self.GAIN_LIMITS
        self.gain = min(max(0.5 * (self._gain_set[0] + self._gain_set[1]), lo), hi)
        return True
