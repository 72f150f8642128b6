"""The stereo measurement pipeline of Appendix A.

detection -> bias correction ``X beta`` (eq. 20) -> triangulation (eq. 19) ->
``Q = T J P J^T T^T`` in the world frame -> :class:`StereoObservation`.

Every pixel tuple is validated before and after the correction; a tuple with NaN/inf,
a non-positive (or below-minimum) disparity, outside the images or outside the bias
fit's disparity support, or whose ``Q`` is not finite positive definite, is rejected
with a reason code (:class:`~dhc_hardware.vision.detection.Reason`) and never passed on.
"""
import logging
from dataclasses import dataclass

import numpy as np
from planner_core.stereo import P_R1, triangulate, world_covariance

from ..errors import HardwareConfigError, MeasurementRejected
from .bias import BiasModel
from .detection import BallDetector, Reason, Rejection

logger = logging.getLogger(__name__)


def _ro(array):
    arr = np.array(array, dtype=float)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class StereoObservation:
    """One triangulated landmark observation, ready for the Kalman filter.

    Attributes
    ----------
    landmark_id : object
        Landmark id of the ball's colour (None if the colour is not mapped).
    color : str or None
    raw_pixels : ndarray, shape ``(3,)``
        Detected centred ``[xL, xR, y]``, px.
    corrected_pixels : ndarray, shape ``(3,)``
        ``X beta``, px.
    point_rig : ndarray, shape ``(3,)``
        Eq. 19 of the corrected pixels, rig (optical) frame, m.
    point_world : ndarray, shape ``(3,)``
        ``T point_rig + t``, m.
    covariance : ndarray, shape ``(3, 3)``
        ``Q = T J P J^T T^T``, world frame, m^2 (``J`` at the corrected pixels, ``P`` the
        bias model's pixel covariance at the raw disparity).
    rig_pose : RigPose
    stamp_ns : int
        Capture time of the pair, ns.
    """

    landmark_id: object
    color: object
    raw_pixels: np.ndarray
    corrected_pixels: np.ndarray
    point_rig: np.ndarray
    point_world: np.ndarray
    covariance: np.ndarray
    rig_pose: object
    stamp_ns: int


@dataclass(frozen=True)
class MeasurementBatch:
    """Result of one image pair: accepted observations and rejection records."""

    observations: tuple
    rejections: tuple
    stamp_ns: int


class MeasurementPipeline:
    """Detection, bias correction, triangulation and world covariance for one robot.

    Parameters
    ----------
    camera : planner_core.stereo.StereoCamera
        The rectified pair (focal length px, baseline m, image size).
    bias_model : BiasModel, optional
        Default: no correction with ``P = P_r1`` of Appendix A.
    detector : BallDetector, optional
        Default: :class:`BallDetector` on ``camera`` with the default colour table.
    landmark_ids : dict, optional
        ``{color name: landmark id}``; default: the colour's index in the table.
    extrapolation_margin : float or None
        Reject raw disparities outside the bias model's training range widened by this
        fraction (``outside_calibration``; default 0: only the fit's support, where ``P``
        was measured); None disables the check.
    """

    def __init__(self, camera, bias_model=None, detector=None, landmark_ids=None,
                 extrapolation_margin=0.0):
        self.camera = camera
        self.bias_model = BiasModel.identity(P_R1) if bias_model is None else bias_model
        self.detector = BallDetector(camera) if detector is None else detector
        if landmark_ids is None:
            landmark_ids = {name: i for i, name in enumerate(self.detector.color_table.names)}
        if not isinstance(landmark_ids, dict):
            raise HardwareConfigError("measurement.landmark_ids: expected a mapping color -> id")
        self.landmark_ids = dict(landmark_ids)
        if extrapolation_margin is not None and not (np.isfinite(extrapolation_margin)
                                                     and extrapolation_margin >= 0):
            raise HardwareConfigError("measurement.extrapolation_margin: must be >= 0 or None")
        self.extrapolation_margin = extrapolation_margin

    # ------------------------------------------------------------ pixels -> observation
    def measure(self, raw_pixels, rig_pose, stamp_ns=0, color=None, landmark_id=None):
        """Turn one raw pixel tuple into an observation.

        Parameters
        ----------
        raw_pixels : array_like, shape ``(3,)``
            Detected centred ``[xL, xR, y]``, px.
        rig_pose : RigPose
            Pose of the rig when the pair was captured.
        stamp_ns : int
        color : str, optional
        landmark_id : optional
            Default: ``landmark_ids[color]``.

        Returns
        -------
        StereoObservation

        Raises
        ------
        MeasurementRejected
            With ``reason`` one of ``malformed``, ``non_finite``, ``outside_image``,
            ``disparity``, ``outside_calibration``, ``bad_pose``, ``covariance``.
        """
        out = self.measure_many([raw_pixels], rig_pose, stamp_ns, [color],
                                None if landmark_id is None else [landmark_id])[0]
        if isinstance(out, MeasurementRejected):
            raise out
        return out

    def measure_many(self, raw_pixels, rig_pose, stamp_ns=0, colors=None, landmark_ids=None):
        """Vectorized :meth:`measure` of several tuples seen from one rig pose.

        Parameters
        ----------
        raw_pixels : sequence of array_like, each shape ``(3,)``
        rig_pose : RigPose
        stamp_ns : int
        colors, landmark_ids : sequence, optional
            One per tuple.

        Returns
        -------
        list
            One :class:`StereoObservation` or :class:`MeasurementRejected` per tuple, in order.
        """
        n = len(raw_pixels)
        colors = [None] * n if colors is None else list(colors)
        out = [None] * n
        try:
            self._check_pose(rig_pose)
        except MeasurementRejected as exc:
            return [exc] * n
        rows, good = [], []
        for i, px in enumerate(raw_pixels):
            try:
                rows.append(self._check_pixels(px))
                good.append(i)
            except MeasurementRejected as exc:
                out[i] = exc
        if not good:
            return out
        cam = self.camera
        raw = np.array(rows)
        with np.errstate(all="ignore"):
            corrected = self.bias_model.correct(raw)
            d_c = corrected[:, 0] - corrected[:, 1]
            finite_c = np.all(np.isfinite(corrected), axis=1)
            ok_d = finite_c & (d_c >= cam.min_disparity_px)
            safe = np.where(ok_d[:, None], corrected, [1.0, 0.0, 0.0])
            p_rig = triangulate(safe, cam.focal_px, cam.baseline)
            pix_cov = self.bias_model.pixel_cov_at(raw[:, 0] - raw[:, 1])
            q = world_covariance(safe, rig_pose.rotation, cam.focal_px, cam.baseline, pix_cov)
            p_world = rig_pose.to_world(p_rig)
            finite = np.all(np.isfinite(p_world), axis=1) & np.all(np.isfinite(q), axis=(1, 2))
            q_safe = np.where(finite[:, None, None], q, np.eye(3))
            pd = np.linalg.eigvalsh(q_safe)[:, 0] > 0
        for j, i in enumerate(good):
            if not finite_c[j]:
                out[i] = MeasurementRejected(str(Reason.NON_FINITE), "corrected pixels not finite")
            elif not ok_d[j]:
                out[i] = MeasurementRejected(str(Reason.DISPARITY), f"corrected disparity "
                                             f"{d_c[j]:.3g} px < {cam.min_disparity_px}")
            elif not finite[j]:
                out[i] = MeasurementRejected(str(Reason.NON_FINITE), "triangulated point not finite")
            elif not pd[j]:
                out[i] = MeasurementRejected(str(Reason.COVARIANCE), "Q is not positive definite")
            else:
                lid = (self.landmark_ids.get(colors[i]) if landmark_ids is None
                       else landmark_ids[i])
                out[i] = StereoObservation(lid, colors[i], _ro(raw[j]), _ro(corrected[j]),
                                           _ro(p_rig[j]), _ro(p_world[j]), _ro(q[j]), rig_pose,
                                           int(stamp_ns))
        return out

    def _check_pose(self, rig_pose):
        ok = False
        try:
            ok = rig_pose.is_valid()
        except (AttributeError, TypeError, ValueError):
            pass
        if not ok:
            raise MeasurementRejected(str(Reason.BAD_POSE), "rig pose is not a finite rotation + translation")

    def _check_pixels(self, raw_pixels):
        try:
            raw = np.array(raw_pixels, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise MeasurementRejected(str(Reason.MALFORMED), "pixels are not numbers") from None
        if raw.shape != (3,):
            raise MeasurementRejected(str(Reason.MALFORMED), f"expected 3 pixels, got shape {raw.shape}")
        if not np.all(np.isfinite(raw)):
            raise MeasurementRejected(str(Reason.NON_FINITE), f"pixels {raw.tolist()}")
        if not self.camera.in_image(raw):
            raise MeasurementRejected(str(Reason.OUTSIDE_IMAGE), f"pixels {raw.tolist()}")
        d = raw[0] - raw[1]
        if not d >= self.camera.min_disparity_px:
            raise MeasurementRejected(str(Reason.DISPARITY),
                                      f"disparity {d:.3g} px < {self.camera.min_disparity_px}")
        if self.extrapolation_margin is not None and \
                not self.bias_model.in_support(d, self.extrapolation_margin):
            raise MeasurementRejected(str(Reason.OUTSIDE_CALIBRATION),
                                      f"disparity {d:.3g} px outside the fit's "
                                      f"{self.bias_model.disparity_range}")
        return raw

    # ------------------------------------------------------------ images -> batch
    def process(self, left, right, rig_pose, stamp_ns=0):
        """Detect every colour in a rectified pair and measure the accepted balls.

        Parameters
        ----------
        left, right : ndarray of uint8, shape ``(height, width, 3)``
            Rectified BGR images.
        rig_pose : RigPose
        stamp_ns : int

        Returns
        -------
        MeasurementBatch
            A bad pose or bad image gives no observations and one ``pair`` rejection.
        """
        try:
            self._check_pose(rig_pose)
            result = self.detector.detect(left, right)
        except MeasurementRejected as exc:
            return MeasurementBatch((), (Rejection(None, Reason(exc.reason), "pair", str(exc)),),
                                    int(stamp_ns))
        observations, rejections = [], list(result.rejections)
        dets = result.detections
        measured = self.measure_many([d.pixels for d in dets], rig_pose, stamp_ns,
                                     [d.color for d in dets]) if dets else []
        for det, res in zip(dets, measured):
            if isinstance(res, MeasurementRejected):
                rejections.append(Rejection(det.color, Reason(res.reason), "pair", str(res),
                                            float(det.left[0]) + self.camera.cx, "left"))
            else:
                observations.append(res)
        return MeasurementBatch(tuple(observations), tuple(rejections), int(stamp_ns))

    def process_frame(self, frame, rig_pose):
        """:meth:`process` on a :class:`~dhc_hardware.camera.base.StereoFrame` (rectified)."""
        return self.process(frame.left, frame.right, rig_pose, frame.stamp_ns)
