"""The triangulation + Kalman-filter core of ``triangulation_kf``, without ROS.

The node and ``dhc-replay`` both run this class, so a replayed bag goes through exactly
the code that ran on the robot.
"""
import collections
import dataclasses
import math

import numpy as np
from dhc_hardware.errors import HardwareConfigError
from scipy import stats


@dataclasses.dataclass(frozen=True)
class Rejected:
    """A measurement that did not reach a filter."""

    reason: str
    detail: str
    color: object = None


@dataclasses.dataclass(frozen=True)
class Fused:
    """An accepted measurement and the filter it updated."""

    landmark_id: int
    color: str
    point: np.ndarray          # (3,) world, m
    covariance: np.ndarray     # (3, 3) world, m^2
    raw_pixels: np.ndarray     # (3,) px
    corrected_pixels: np.ndarray
    rig_rotation: np.ndarray   # (3, 3) rig -> world
    rig_translation: np.ndarray
    stamp_ns: int


@dataclasses.dataclass(frozen=True)
class Sighting:
    """A ball seen in an image but not measured (at the image border, partly occluded, in
    one camera only): where it roughly is, so that the rig can be re-aimed at it. Never fused.

    Attributes
    ----------
    landmark_id : int
    color : str
    reason : str
        Why it was not measured (the rejection reason).
    point : ndarray, shape ``(3,)``
        World position, m: the blob's bearing (its column in the image it was seen in)
        at the depth of the landmark's current estimate, the estimate's height in the
        rig frame kept.
    stamp_ns : int
    """

    landmark_id: int
    color: str
    reason: str
    point: np.ndarray
    stamp_ns: int


@dataclasses.dataclass(frozen=True)
class PairResult:
    """What one image pair (or one recorded observation) produced."""

    fused: tuple
    rejected: tuple
    sightings: tuple = ()


class LandmarkEstimator:
    """One Kalman filter per landmark fed by stereo measurements.

    Parameters
    ----------
    landmark_ids, means, covariances, colors : sequences of length M
        The bundle's landmarks: ids, prior means (3,) m, prior covariances (3, 3) m^2 and
        ball colour names.
    pipeline : dhc_hardware.vision.measurement.MeasurementPipeline or None
        Detection + bias correction + triangulation; None for observation-only replay.
    mount : dhc_hardware.vision.rig.RigMount or None
    robot_id : str
        Recorded as the observer of every fused measurement.
    max_range_m : float
        Measurements farther than this from the rig are rejected, m.
    gate_probability : float
        Chi-square (3 dof) gate on the innovation; >= 1 disables it.
    rig_position_sigma_m, rig_yaw_sigma_rad, rig_tilt_sigma_rad : float
        Standard deviation of the rig pose used for triangulation (motion capture noise,
        pan-servo quantization, mount calibration): beyond the paper's
        ``Q = T J P J^T T^T``, which assumes a perfectly known rig pose, the measurement
        covariance gets ``sigma_p^2 I + sigma_yaw^2 r_perp r_perp^T
        + sigma_tilt^2 |r_h|^2 e_z e_z^T`` (``r_h`` = the horizontal lever arm from the rig
        to the point, ``r_perp`` = ``r_h`` turned by 90 degrees), so the filter stays
        consistent when the pixel noise is smaller than the pose noise.
    """

    def __init__(self, landmark_ids, means, covariances, colors, pipeline=None, mount=None,
                 robot_id="r1", max_range_m=1.0, gate_probability=0.9999,
                 rig_position_sigma_m=0.0, rig_yaw_sigma_rad=0.0, rig_tilt_sigma_rad=0.0):
        from planner_core.kalman import LandmarkFilter
        self.filters = {int(i): LandmarkFilter(m, c) for i, m, c in zip(landmark_ids, means, covariances)}
        self.colors = {int(i): str(c) for i, c in zip(landmark_ids, colors)}
        self.observers = {i: [] for i in self.filters}
        self.pipeline = pipeline
        self.mount = mount
        self.robot_id = robot_id
        self.max_range_m = float(max_range_m)
        self.gate = math.inf if gate_probability >= 1.0 else float(stats.chi2.ppf(gate_probability, 3))
        self.rejections = collections.Counter()
        self.accepted = 0
        self.rig_position_sigma_m = float(rig_position_sigma_m)
        self.rig_yaw_sigma_rad = float(rig_yaw_sigma_rad)
        self.rig_tilt_sigma_rad = float(rig_tilt_sigma_rad)

    def pose_covariance(self, point, rig_translation):
        """World-frame covariance (3, 3) added to Q for the rig pose uncertainty, m^2."""
        lever = np.asarray(point, float) - np.asarray(rig_translation, float)
        perp = np.array([-lever[1], lever[0], 0.0])
        horizontal2 = lever[0] ** 2 + lever[1] ** 2
        return (self.rig_position_sigma_m ** 2 * np.eye(3)
                + self.rig_yaw_sigma_rad ** 2 * np.outer(perp, perp)
                + self.rig_tilt_sigma_rad ** 2 * horizontal2 * np.diag([0.0, 0.0, 1.0]))

    def rig_pose(self, robot_pose, pan):
        """Rig pose from the robot's planar pose (x m, y m, yaw rad) and the pan angle (rad)."""
        from dhc_hardware.vision.rig import RigPose
        return RigPose.from_robot(*robot_pose, pan, self.mount)

    def process_pair(self, left, right, robot_pose, pan, stamp_ns):
        """Detect, triangulate and fuse every ball of a rectified pair.

        Returns
        -------
        PairResult
        """
        rig = self.rig_pose(robot_pose, pan)
        batch = self.pipeline.process(left, right, rig, stamp_ns)
        rejected = [Rejected(str(r.reason), f"{r.side}: {r.message}", r.color)
                    for r in batch.rejections if str(r.reason) != "missing"]   # missing = not in view
        sightings = tuple(s for s in (self.sighting(r, rig, stamp_ns) for r in batch.rejections) if s is not None)
        fused = []
        for obs in batch.observations:
            if obs.landmark_id is None or int(obs.landmark_id) not in self.filters:
                rejected.append(Rejected("unknown_landmark", "colour is not a landmark of the bundle", obs.color))
                continue
            rng = float(np.linalg.norm(obs.point_rig))
            if rng > self.max_range_m:
                rejected.append(Rejected("max_range", f"range {rng:.2f} m > {self.max_range_m} m", obs.color))
                continue
            q = np.asarray(obs.covariance, float) + self.pose_covariance(obs.point_world, obs.rig_pose.translation)
            item = Fused(int(obs.landmark_id), str(obs.color), np.asarray(obs.point_world, float),
                         q, np.asarray(obs.raw_pixels, float),
                         np.asarray(obs.corrected_pixels, float), np.asarray(obs.rig_pose.rotation, float),
                         np.asarray(obs.rig_pose.translation, float), int(stamp_ns))
            why = self._fuse(item)
            if why is None:
                fused.append(item)
            else:
                rejected.append(why)
        for r in rejected:
            self.rejections[r.reason] += 1
        return PairResult(tuple(fused), tuple(rejected), sightings)

    def sighting(self, rejection, rig, stamp_ns):
        """The :class:`Sighting` of a rejected ball located in one image, or None (not
        seen, not a landmark of the bundle, or its estimate behind the rig).

        Parameters
        ----------
        rejection : dhc_hardware.vision.detection.Rejection
        rig : dhc_hardware.vision.rig.RigPose
            Rig pose of the pair (rig optical frame at mid-baseline: x right, y down, z
            forward; the left camera at ``x = -b/2``).
        stamp_ns : int
        """
        if not rejection.seen_in or not math.isfinite(rejection.column_px):
            return None
        ids = [i for i, c in self.colors.items() if c == rejection.color]
        if len(ids) != 1:
            return None
        cam = self.pipeline.camera
        kf = self.filters[ids[0]]
        rot, t = np.asarray(rig.rotation, float), np.asarray(rig.translation, float)
        in_rig = rot.T @ (kf.mean - t)
        depth = float(in_rig[2])
        if not depth > 1e-3:
            return None
        half = 0.5 * cam.baseline * (1.0 if rejection.seen_in == "left" else -1.0)
        x = depth * (rejection.column_px - cam.cx) / cam.focal_px - half
        point = rot @ np.array([x, in_rig[1], depth]) + t
        return Sighting(ids[0], str(rejection.color), str(rejection.reason), point, int(stamp_ns))

    def process_observation(self, fused):
        """Fuse an already triangulated observation (replay of an observation-only bag).

        Returns
        -------
        PairResult
        """
        if fused.landmark_id not in self.filters:
            r = Rejected("unknown_landmark", f"landmark {fused.landmark_id} not in the bundle", fused.color)
            self.rejections[r.reason] += 1
            return PairResult((), (r,))
        why = self._fuse(fused)
        if why is not None:
            self.rejections[why.reason] += 1
            return PairResult((), (why,))
        return PairResult((fused,), ())

    def _fuse(self, item):
        kf = self.filters[item.landmark_id]
        if not (np.all(np.isfinite(item.point)) and np.all(np.isfinite(item.covariance))):
            return Rejected("non_finite", "point or covariance not finite", item.color)
        innov = item.point - kf.mean
        try:
            d2 = float(innov @ np.linalg.solve(kf.covariance + item.covariance, innov))
        except np.linalg.LinAlgError:
            return Rejected("covariance", "innovation covariance singular", item.color)
        if d2 > self.gate:
            return Rejected("innovation_gate", f"squared Mahalanobis innovation {d2:.1f} > {self.gate:.1f}",
                            item.color)
        try:
            kf.update(item.point, item.covariance)
        except ValueError as exc:
            return Rejected("filter", str(exc), item.color)
        self.observers[item.landmark_id].append(self.robot_id)
        self.accepted += 1
        return None

    def estimates(self):
        """``[(id, colour, mean (3,), covariance (3, 3), n_updates, observers), ...]`` by id."""
        return [(i, self.colors[i], kf.mean.copy(), kf.covariance.copy(), kf.n_updates, list(self.observers[i]))
                for i, kf in sorted(self.filters.items())]


@dataclasses.dataclass
class EstimatorSetup:
    """A LandmarkEstimator with what the node keeps next to it."""

    estimator: object
    params: dict
    calibration: object = None
    camera: object = None
    needs_rectify: bool = False
    motion_limits: object = dataclasses.field(default_factory=lambda: MotionLimits())


def _estimator_kwargs(params):
    """LandmarkEstimator keyword arguments from node parameters (as the node passes them)."""
    return {"robot_id": params["robot_id"], "max_range_m": params["max_range_m"],
            "gate_probability": params["innovation_gate_probability"],
            "rig_position_sigma_m": params.get("rig_position_sigma_m", 0.0),
            "rig_yaw_sigma_rad": params.get("rig_yaw_sigma_rad", 0.0),
            "rig_tilt_sigma_rad": params.get("rig_tilt_sigma_rad", 0.0)}


def build_estimator(params, priors, with_pipeline=True, calibration=None):
    """The LandmarkEstimator of a ``triangulation_kf`` node with parameters ``params``.

    Used by the node itself and by ``dhc-replay``, so a replay fuses exactly as the robot did.

    Parameters
    ----------
    params : dict
        Complete ``triangulation_kf`` parameters (defaults merged).
    priors : object
        ``ids``, ``colors``, ``means`` ``(M, 3)`` and ``covariances`` ``(M, 3, 3)`` of the
        landmarks (e.g. ``load_bundle(path).landmarks``).
    with_pipeline : bool
        Build the image pipeline (calibration, bias model); False for observation-only
        replay, which needs only the filters and the gate.
    calibration : dhc_hardware.camera.calibration.StereoCalibration, optional
        The (downsampled) pair of the images; default from ``params``
        (``dhc_hardware.factory.stereo_calibration``). ``dhc-replay`` passes the camera
        of a bag's ``camera_info``.

    Returns
    -------
    EstimatorSetup

    Raises
    ------
    HardwareConfigError
        Bad ``pixel_covariance``, calibration or bias file.
    """
    if not with_pipeline:
        est = LandmarkEstimator(priors.ids, priors.means, priors.covariances, priors.colors, None, None,
                                **_estimator_kwargs(params))
        return EstimatorSetup(est, dict(params), motion_limits=MotionLimits.from_params(params))
    from dhc_hardware.factory import stereo_calibration
    from dhc_hardware.vision.bias import BiasModel
    from dhc_hardware.vision.measurement import MeasurementPipeline
    from dhc_hardware.vision.rig import RigMount
    from planner_core import stereo
    if calibration is None:
        calibration = stereo_calibration(params)
    camera = calibration.rectified_camera(min_disparity_px=params["min_disparity_px"])
    if params["bias_file"]:
        bias = BiasModel.load(params["bias_file"])
    else:
        pc = {"P_r1": stereo.P_R1, "P_r2": stereo.P_R2}.get(params["pixel_covariance"])
        if pc is None:
            raise HardwareConfigError(f"pixel_covariance: {params['pixel_covariance']!r} is not P_r1 or P_r2")
        bias = BiasModel.identity(pc)
    floor = float(params.get("pixel_sigma_floor_px", 0.0)) ** 2 * np.eye(3)
    if floor.any():
        table = None if bias.cov_table is None else np.asarray(bias.cov_table) + floor
        bias = dataclasses.replace(bias, pixel_cov=np.asarray(bias.pixel_cov) + floor, cov_table=table)
    colors = [str(c) for c in priors.colors]
    pipeline = MeasurementPipeline(camera, bias_model=bias,
                                   landmark_ids={c: int(i) for i, c in zip(priors.ids, colors)},
                                   extrapolation_margin=0.1 if params["bias_file"] else None)
    mount = RigMount(height=params["mount_height_m"], forward_offset=params["mount_forward_m"],
                     tilt=params["mount_tilt_rad"])
    est = LandmarkEstimator(priors.ids, priors.means, priors.covariances, colors, pipeline, mount,
                            **_estimator_kwargs(params))
    needs_rectify = bool(np.any(calibration.D1) or np.any(calibration.D2)
                         or not np.allclose(calibration.R1, np.eye(3)))
    return EstimatorSetup(est, dict(params), calibration, camera, needs_rectify,
                          MotionLimits.from_params(params))


class StampedHistory:
    """The last few seconds of a stamped signal, looked up at a time (like a tf buffer).

    :meth:`at` returns the newest sample (in arrival order) not after the requested
    stamp (the robot holds still while it captures, so no interpolation is needed); if
    there is none, the oldest sample when it is at most ``tolerance_ns`` later; else None.
    Samples older than ``horizon_ns`` before the newest one are dropped.
    """

    def __init__(self, horizon_ns=30_000_000_000, tolerance_ns=250_000_000):
        self.tolerance_ns = tolerance_ns
        self.horizon_ns = horizon_ns
        self.samples = collections.deque()

    def newest_stamp(self):
        """Largest stamp held, ns, or None when empty."""
        return max((t for t, _ in self.samples), default=None)

    def add(self, stamp_ns, value):
        self.samples.append((stamp_ns, value))
        while self.samples and self.samples[0][0] < stamp_ns - self.horizon_ns:
            self.samples.popleft()

    def between(self, start_ns, end_ns):
        """Values in effect during ``[start_ns, end_ns]``: the one at ``start_ns`` (if any)
        and every later sample up to ``end_ns``, in stamp order."""
        rows = sorted(self.samples, key=lambda r: r[0])
        first = [v for t, v in rows if t <= start_ns][-1:]
        return first + [v for t, v in rows if start_ns < t <= end_ns]

    def spanning(self, start_ns, end_ns):
        """:meth:`between`, plus the first sample stamped after ``end_ns`` when no sample
        lies in ``(start_ns, end_ns]``: then nothing read the signal during the window, and
        only the next reading shows whether it changed (a stalled servo driver: readings
        0.83 s before and 0.16 s after an image, 0.2 rad apart). A signal read during the
        window is judged from those readings alone, so motion that starts after the end
        never counts."""
        rows = sorted(self.samples, key=lambda r: r[0])
        values = self.between(start_ns, end_ns)
        if any(start_ns < t <= end_ns for t, _ in rows):
            return values
        return values + [v for t, v in rows if t > end_ns][:1]

    def at(self, stamp_ns):
        best = None
        for t, v in reversed(self.samples):
            if t <= stamp_ns:
                return v
            best = (t, v)
        if best is not None and best[0] - stamp_ns <= self.tolerance_ns:
            return best[1]
        return None


@dataclasses.dataclass(frozen=True)
class MotionLimits:
    """How still the rig must have been before an image pair is used.

    A signal that was not read during the window (a stalled servo driver: readings 0.8 s
    before and 0.16 s after the image, 0.2 rad apart) is judged from the readings that
    bracket the window (:meth:`StampedHistory.spanning`), so a swing between them counts
    as moving rather than as still.

    The estimator takes one rig pose per pair; if the base or the pan servo moved during
    ``window_s`` before the image stamp, the image and that pose disagree (the exposure
    happened while the rig swung), which shows up as an error of several pixels that Q
    does not model. Such pairs are rejected (reason ``rig_moving``).

    Attributes
    ----------
    window_s : float
        Look-back before the image stamp, s; 0 disables the check.
    max_position_m : float
        Largest allowed range of the motion-capture position in the window, m.
    max_yaw_rad : float
        Largest allowed range of the motion-capture yaw in the window, rad.
    max_pan_rad : float
        Largest allowed range of the pan angle in the window, rad.
    """

    window_s: float = 0.15
    max_position_m: float = 0.01
    max_yaw_rad: float = 0.02
    max_pan_rad: float = 0.01

    @classmethod
    def from_params(cls, params):
        """From ``triangulation_kf`` parameters (``rig_still_*``); missing keys = defaults."""
        d = cls()
        limits = cls(float(params.get("rig_still_window_s", d.window_s)),
                     float(params.get("rig_still_max_position_m", d.max_position_m)),
                     float(params.get("rig_still_max_yaw_rad", d.max_yaw_rad)),
                     float(params.get("rig_still_max_pan_rad", d.max_pan_rad)))
        for name in ("window_s", "max_position_m", "max_yaw_rad", "max_pan_rad"):
            value = getattr(limits, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise HardwareConfigError(f"rig_still_{name}: must be a finite number >= 0, got {value!r}")
        return limits

    def check(self, poses, pans, stamp):
        """None if the rig was still before ``stamp`` (ns), else a :class:`Rejected`.

        Parameters
        ----------
        poses : StampedHistory
            Motion-capture ``(x, y, yaw)`` samples (m, m, rad).
        pans : StampedHistory
            Pan angle samples, rad.
        stamp : int
            Image stamp, ns.
        """
        if self.window_s <= 0.0:
            return None
        start = stamp - int(self.window_s * 1e9)
        # a signal not read during the window is judged from the readings that bracket it
        # (the node decides a pair only once readings stamped at or after it are in)
        xyyaw = np.array(poses.spanning(start, stamp), dtype=float).reshape(-1, 3)
        pan = np.array(pans.spanning(start, stamp), dtype=float)
        moved = []
        if len(xyyaw) > 1:
            span = np.ptp(xyyaw[:, :2], axis=0)
            yaw = np.unwrap(xyyaw[:, 2])
            if float(np.hypot(*span)) > self.max_position_m:
                moved.append(f"base moved {float(np.hypot(*span)) * 1000:.1f} mm")
            if float(np.ptp(yaw)) > self.max_yaw_rad:
                moved.append(f"base turned {math.degrees(float(np.ptp(yaw))):.2f} deg")
        if len(pan) > 1 and float(np.ptp(np.unwrap(pan))) > self.max_pan_rad:
            moved.append(f"pan moved {math.degrees(float(np.ptp(np.unwrap(pan)))):.2f} deg")
        if not moved:
            return None
        return Rejected("rig_moving", f"{', '.join(moved)} in the {self.window_s * 1000:.0f} ms before the image")


def pan_from_joint_state(names, positions, joint):
    """The pan angle of a ``sensor_msgs/JointState`` (rad), taken by joint name; None if absent.

    The entry named ``joint``; a message without names and with a single position is
    that joint (a bare servo). Wheel joints listed before it are never taken.
    """
    names = list(names)
    if joint in names:
        k = names.index(joint)
    elif not names and len(positions) == 1:
        k = 0
    else:
        return None
    return float(positions[k]) if k < len(positions) else None


def stamp_ns(header):
    """Stamp of a std_msgs/Header (or any object with ``stamp.sec``/``stamp.nanosec``), ns."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def yaw_of(q):
    """Yaw (rad) of a quaternion with attributes ``x, y, z, w``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def image_to_array(msg):
    """BGR uint8 array ``(H, W, 3)`` of a sensor_msgs/Image (bgr8, rgb8 or mono8).

    Works on rclpy messages and on messages decoded from a bag (``data`` as bytes, a list
    or a numpy array).

    Raises
    ------
    ValueError
        Unsupported encoding or inconsistent size.
    """
    channels = {"bgr8": 3, "rgb8": 3, "mono8": 1}.get(msg.encoding)
    if channels is None:
        raise ValueError(f"unsupported encoding {msg.encoding!r}")
    arr = np.frombuffer(bytes(np.asarray(msg.data, dtype=np.uint8).ravel()), dtype=np.uint8)
    if arr.size != msg.height * msg.step or msg.step < msg.width * channels:
        raise ValueError(f"image data of {arr.size} bytes for {msg.height} rows of {msg.step}")
    arr = arr.reshape(msg.height, msg.step)[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
    if msg.encoding == "rgb8":
        arr = arr[:, :, ::-1]
    if channels == 1:
        arr = np.repeat(arr, 3, axis=2)
    return np.ascontiguousarray(arr)
