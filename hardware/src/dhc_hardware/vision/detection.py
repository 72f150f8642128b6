"""Ball detection per colour in a rectified stereo pair, with sub-pixel centroids.

Each image is converted to HSV once; a hue look-up table (``cv2.LUT``) and one
``cv2.inRange`` on saturation/value label every pixel with the colour of the
:class:`~dhc_hardware.vision.colors.ColorTable` that accepts it. The pixels of each colour
present are split into 8-connected blobs (``cv2.connectedComponentsWithStats`` inside
their bounding box only) and the single blob of that colour is located
to sub-pixel accuracy by a *coverage-weighted* centroid: the local background colour
``bg`` is the mean of a ring of pixels around the blob, the blob's reference colour
``c`` the mean of its thresholded pixels, and every pixel of the blob and of its
one-pixel border gets the weight ``(I - bg) . (c - bg) / |c - bg|^2``, which is linear
in the fraction of the pixel covered by the ball. The result per colour is the centred
pixel tuple ``[xL, xR, y]`` of :mod:`planner_core.stereo` (``y`` is the mean of the two
rows) or a :class:`Rejection` with a reason code.
"""
import enum
import logging
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..errors import HardwareConfigError, MeasurementRejected
from .colors import default_color_table

logger = logging.getLogger(__name__)


class Reason(str, enum.Enum):
    """Reason codes of rejected detections and measurements."""

    MISSING = "missing"                # no blob of the colour (in ``side``)
    TOO_SMALL = "too_small"            # only blobs below ``min_area_px``
    AMBIGUOUS = "ambiguous"            # several blobs of the colour
    BORDER = "border"                  # blob touches the image border (ball cut off)
    OCCLUDED = "occluded"              # another ball / colour touches or crowds the blob
    LOW_CONTRAST = "low_contrast"      # blob colour too close to the local background
    EPIPOLAR = "epipolar"              # |yL - yR| too large for a rectified pair
    DISPARITY = "disparity"            # disparity below the camera's minimum (or negative)
    NON_FINITE = "non_finite"          # NaN or inf pixels / results
    OUTSIDE_IMAGE = "outside_image"    # pixel tuple outside the images
    MALFORMED = "malformed"            # not a tuple of three numbers
    OUTSIDE_CALIBRATION = "outside_calibration"  # disparity outside the bias fit's support
    BAD_POSE = "bad_pose"              # rig pose not a finite rotation + translation
    BAD_IMAGE = "bad_image"            # image of the wrong shape / type
    COVARIANCE = "covariance"          # Q not finite positive definite

    def __str__(self):
        return self.value


@dataclass(frozen=True)
class Rejection:
    """A colour that produced no measurement.

    Attributes
    ----------
    color : str or None
    reason : Reason
    side : str
        ``"left"``, ``"right"``, ``"both"`` or ``"pair"``.
    message : str
    column_px : float
        Where the ball was nevertheless seen: the column (pixel coordinates, pixel centres
        at integers) of its blob in the image ``seen_in``, px; NaN when it was seen in
        neither image (or only as blobs too small or too many to locate).
    seen_in : str
        ``"left"``, ``"right"`` or ``""`` (not seen).
    """

    color: object
    reason: Reason
    side: str
    message: str = ""
    column_px: float = float("nan")
    seen_in: str = ""

    def seen_at(self, column_px, side):
        """This rejection, with the ball seen at ``column_px`` in image ``side``."""
        return replace(self, column_px=float(column_px), seen_in=side)

    def to_error(self):
        """The equivalent :class:`MeasurementRejected`."""
        return MeasurementRejected(str(self.reason), f"{self.color} ({self.side}) {self.message}")


@dataclass(frozen=True)
class BallDetection:
    """A ball found in both images.

    Attributes
    ----------
    color : str
    pixels : ndarray, shape ``(3,)``
        Centred ``[xL, xR, y]``, px (``y`` = mean of the two rows).
    left, right : ndarray, shape ``(2,)``
        Centred ``(x, y)`` centroid in each image, px.
    area_left, area_right : int
        Thresholded blob areas, px.
    """

    color: str
    pixels: np.ndarray
    left: np.ndarray
    right: np.ndarray
    area_left: int
    area_right: int


@dataclass(frozen=True)
class DetectionResult:
    """Detections and rejections of one stereo pair (every colour appears in one of them)."""

    detections: tuple
    rejections: tuple

    def by_color(self):
        """``{color: BallDetection}``."""
        return {d.color: d for d in self.detections}


@dataclass(frozen=True)
class DetectorConfig:
    """Detection parameters (pixel values refer to the processed image).

    Parameters
    ----------
    min_area_px : int
        Blobs with fewer thresholded pixels are ignored as noise; a colour with only such
        blobs is rejected as ``too_small``.
    max_dy_px : float
        Largest accepted ``|yL - yR|`` of a match, px.
    border_margin_px : int
        A blob whose thresholded pixels come closer than this to the image edge is
        rejected (``border``); 1 rejects blobs touching the outermost pixel row/column.
    ring_px : int
        Width of the background ring around a blob (beyond its 1-px border), px.
    min_contrast : float
        Smallest ``|c - bg|`` (8-bit DN) of a blob against its background.
    max_foreign_dn : float or None
        Largest distance (8-bit DN) of a pixel within ``ring_px + 1`` px of the blob from
        the colour plane spanned by the background and the ball colour (which contains every
        shaded, partially covered ball pixel); farther pixels are another object next to the
        ball (e.g. a distant ball too faint to threshold) and the blob is rejected
        (``occluded``). None disables the check (textured backgrounds). Pixels of another
        colour's blob and its 1-px edge are left out of this check and of the background
        ring; a blob whose 1-px edge meets them (another colour within 2 px) is rejected as
        ``occluded`` in any case.
    coarse_factor : int
        Locate the colours first on every ``coarse_factor``-th pixel of each row and column,
        then process only those regions at full resolution (1: no coarse pass; 0: automatic,
        ``width // 320``). Blobs smaller than about ``coarse_factor**2`` px may then be
        reported missing instead of too small.
    """

    min_area_px: int = 2
    max_dy_px: float = 1.0
    border_margin_px: int = 1
    ring_px: int = 2
    min_contrast: float = 20.0
    max_foreign_dn: float = 10.0
    coarse_factor: int = 0

    def __post_init__(self):
        if not (int(self.min_area_px) == self.min_area_px and self.min_area_px >= 1):
            raise HardwareConfigError("detector.min_area_px: must be an integer >= 1")
        if not (np.isfinite(self.max_dy_px) and self.max_dy_px > 0):
            raise HardwareConfigError("detector.max_dy_px: must be positive")
        if not (int(self.border_margin_px) == self.border_margin_px and self.border_margin_px >= 0):
            raise HardwareConfigError("detector.border_margin_px: must be an integer >= 0")
        if not (int(self.ring_px) == self.ring_px and self.ring_px >= 1):
            raise HardwareConfigError("detector.ring_px: must be an integer >= 1")
        if not (np.isfinite(self.min_contrast) and self.min_contrast >= 0):
            raise HardwareConfigError("detector.min_contrast: must be >= 0")
        if self.max_foreign_dn is not None and not (np.isfinite(self.max_foreign_dn)
                                                    and self.max_foreign_dn > 0):
            raise HardwareConfigError("detector.max_foreign_dn: must be positive or None")
        if not (int(self.coarse_factor) == self.coarse_factor and self.coarse_factor >= 0):
            raise HardwareConfigError("detector.coarse_factor: must be an integer >= 0")

    @classmethod
    def for_width(cls, width, **kwargs):
        """Defaults scaled from the 54-px-wide images of §VII to an image ``width`` px wide.

        Areas scale with ``(width / 54)^2``, ``max_dy_px`` linearly and the ring width
        with its square root; keyword arguments override the result.
        """
        k = max(float(width) / 54.0, 1e-3)
        base = dict(min_area_px=max(2, int(round(2 * k * k))), max_dy_px=max(1.0, k),
                    border_margin_px=1, ring_px=max(2, int(round(2 * k ** 0.5))))
        base.update(kwargs)
        return cls(**base)


def _kernel(size):
    return np.ones((size, size), np.uint8)


class BallDetector:
    """Find each colour's ball in a rectified stereo pair.

    Parameters
    ----------
    camera : planner_core.stereo.StereoCamera
        The rectified pair (image size, principal point).
    color_table : ColorTable, optional
        Default :func:`~dhc_hardware.vision.colors.default_color_table`.
    config : DetectorConfig, optional
        Default :meth:`DetectorConfig.for_width` of the camera's width.
    """

    def __init__(self, camera, color_table=None, config=None):
        self.camera = camera
        self.color_table = default_color_table() if color_table is None else color_table
        self.config = DetectorConfig.for_width(camera.width) if config is None else config
        self._coarse = self.config.coarse_factor or max(1, camera.width // 320)
        self._groups = self._threshold_groups()
        self._names = self.color_table.names
        self._k3 = _kernel(3)
        self._k_outer = _kernel(2 * (self.config.ring_px + 1) + 1)
        self._shape = (camera.height, camera.width, 3)

    # ---------------------------------------------------------------- public
    def detect(self, left, right):
        """Detect every colour in a rectified BGR pair.

        Parameters
        ----------
        left, right : ndarray of uint8, shape ``(height, width, 3)``

        Returns
        -------
        DetectionResult

        Raises
        ------
        MeasurementRejected
            ``bad_image`` if an image is not a BGR uint8 array of the camera's size.
        """
        found_l = self.detect_image(left, "left")
        found_r = self.detect_image(right, "right")
        cx, cy, cfg = self.camera.cx, self.camera.cy, self.config
        detections, rejections = [], []
        for name in self._names:
            a, b = found_l[name], found_r[name]
            if isinstance(a, Rejection) or isinstance(b, Rejection):
                rejections.append(_combine(name, a, b))
                continue
            (ul, vl, al), (ur, vr, ar) = a, b
            if abs(vl - vr) > cfg.max_dy_px:
                rejections.append(Rejection(name, Reason.EPIPOLAR, "pair",
                                            f"|yL - yR| = {abs(vl - vr):.2f} px > {cfg.max_dy_px}", ul, "left"))
                continue
            d = ul - ur
            if d < self.camera.min_disparity_px:
                rejections.append(Rejection(name, Reason.DISPARITY, "pair",
                                            f"disparity {d:.2f} px < {self.camera.min_disparity_px}", ul, "left"))
                continue
            pix = np.array([ul - cx, ur - cx, 0.5 * (vl + vr) - cy])
            detections.append(BallDetection(name, pix, np.array([ul - cx, vl - cy]),
                                            np.array([ur - cx, vr - cy]), int(al), int(ar)))
        return DetectionResult(tuple(detections), tuple(rejections))

    def detect_image(self, image, side="left"):
        """Per-colour blob centroid of one image.

        Returns
        -------
        dict
            ``{color: (u, v, area)}`` (column/row of the centroid in pixel coordinates,
            pixel centres at integers) or ``{color: Rejection}``.
        """
        image = self._check(image, side)
        names = self._names
        out = {}
        if self._coarse == 1:
            labels = self._labels(image)
            union = cv2.compare(labels, 0, cv2.CMP_GT)
            for k, name in enumerate(names):
                out[name] = self._find(image, labels, union, k, side, (0, 0), image.shape)
            return out
        rois = self._coarse_rois(image, self._coarse)
        for k, name in enumerate(names):
            if k not in rois:
                out[name] = Rejection(name, Reason.MISSING, side)
                continue
            ox, oy, w, h = rois[k]
            sub = image[oy:oy + h, ox:ox + w]
            labels = self._labels(sub)
            union = cv2.compare(labels, 0, cv2.CMP_GT)
            found = self._find(sub, labels, union, k, side, (ox, oy), image.shape)
            out[name] = found if isinstance(found, Rejection) else \
                (found[0] + ox, found[1] + oy, found[2])
        return out

    def _find(self, image, labels, union, k, side, offset, full_shape):
        name = self._names[k]
        mask = cv2.compare(labels, k + 1, cv2.CMP_EQ)
        roi = cv2.boundingRect(mask)
        if roi[2] == 0:
            return Rejection(name, Reason.MISSING, side)
        return self._locate(image, mask, roi, union, name, side, offset, full_shape)

    def _labels(self, image):
        """``1 + colour index`` of every thresholded pixel of a BGR image, 0 elsewhere."""
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        hue = cv2.extractChannel(hsv, 0)
        labels = None
        for lut, lo, hi in self._groups:
            part = cv2.bitwise_and(cv2.LUT(hue, lut), cv2.inRange(hsv, lo, hi))
            labels = part if labels is None else cv2.bitwise_or(labels, part)
        return labels

    def _coarse_rois(self, image, f):
        """``{colour index: (x, y, w, h)}`` full-resolution regions found at 1/f scale."""
        height, width = image.shape[:2]
        # every f-th pixel: blobs above min_area_px (>= f^2 for wide images) are not missed
        small = np.ascontiguousarray(image[f // 2::f, f // 2::f])
        labels = self._labels(small)
        pad = 2 * f + self.config.ring_px + 2
        rois = {}
        for k in range(len(self.color_table)):
            x, y, w, h = cv2.boundingRect(cv2.compare(labels, k + 1, cv2.CMP_EQ))
            if w == 0:
                continue
            x0, y0 = max(x * f - pad, 0), max(y * f - pad, 0)
            x1, y1 = min((x + w) * f + pad, width), min((y + h) * f + pad, height)
            rois[k] = (x0, y0, x1 - x0, y1 - y0)
        return rois

    # ---------------------------------------------------------------- internals
    def _threshold_groups(self):
        """``[(hue LUT, hsv lower, hsv upper)]``, one per distinct saturation/value range.

        The LUT maps an OpenCV hue to ``1 + index`` of the colour accepting it (0: none).
        """
        groups = {}
        for k, col in enumerate(self.color_table):
            key = col.saturation + col.value
            lut = groups.setdefault(key, np.zeros(256, np.uint8))
            for lo, hi in col.hue_ranges:
                lut[lo:hi + 1] = k + 1
        return [(lut, np.array([0, s0, v0], np.uint8), np.array([255, s1, v1], np.uint8))
                for (s0, s1, v0, v1), lut in groups.items()]

    def _check(self, image, side):
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != self._shape:
            desc = (f"{image.dtype} {image.shape}" if isinstance(image, np.ndarray)
                    else type(image).__name__)
            raise MeasurementRejected(str(Reason.BAD_IMAGE),
                                      f"{side} image must be uint8 {self._shape}, got {desc}")
        return np.ascontiguousarray(image)

    def _locate(self, image, mask, roi, union, name, side, offset, full_shape):
        """Centroid ``(u, v, area)`` of the colour's single blob in ``image`` (a region of
        the full image at ``offset``), or a Rejection."""
        cfg = self.config
        height, width = mask.shape
        rx, ry, rw, rh = roi  # bounding box of the colour: connected components only there
        _, labels, stats, _ = cv2.connectedComponentsWithStats(
            np.ascontiguousarray(mask[ry:ry + rh, rx:rx + rw]), connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        big = np.flatnonzero(areas >= cfg.min_area_px) + 1
        if len(big) == 0:
            return Rejection(name, Reason.TOO_SMALL, side, f"largest blob {areas.max()} px")
        if len(big) > 1:
            return Rejection(name, Reason.AMBIGUOUS, side, f"{len(big)} blobs")
        k = int(big[0])
        x0, y0, w, h, area = (int(v) for v in stats[k])
        x0, y0 = x0 + rx, y0 + ry
        mg, (ox, oy), (full_h, full_w) = cfg.border_margin_px, offset, full_shape[:2]
        column = x0 + ox + 0.5 * (w - 1)       # bbox centre, full-image pixel coordinates
        if x0 + ox < mg or y0 + oy < mg or x0 + ox + w > full_w - mg or y0 + oy + h > full_h - mg:
            return Rejection(name, Reason.BORDER, side, f"bbox ({x0 + ox}, {y0 + oy}, {w}, {h})", column, side)
        pad = cfg.ring_px + 1
        X0, Y0 = max(x0 - pad, 0), max(y0 - pad, 0)
        X1, Y1 = min(x0 + w + pad, width), min(y0 + h + pad, height)
        own = np.zeros((Y1 - Y0, X1 - X0), np.uint8)
        own[y0 - Y0:y0 - Y0 + h, x0 - X0:x0 - X0 + w] = \
            labels[y0 - ry:y0 - ry + h, x0 - rx:x0 - rx + w] == k
        near = cv2.dilate(own, self._k3)
        outer = cv2.dilate(own, self._k_outer)
        union_c = union[Y0:Y1, X0:X1]
        others = cv2.bitwise_and(union_c, cv2.bitwise_not(mask[Y0:Y1, X0:X1]))
        # another colour's blob and its 1-px blended edge ("halo"); where it meets the
        # ball's own 1-px edge (``near``: the centroid's support), it biases the centroid
        halo = cv2.dilate(others, self._k3)
        if cv2.countNonZero(cv2.bitwise_and(near, halo)):
            return Rejection(name, Reason.OCCLUDED, side,
                             "another colour within 2 px (occlusion or crowding)", column, side)
        crop = image[Y0:Y1, X0:X1]
        # background ring: beyond the ball's edge, without other colours and their edges
        ring = cv2.bitwise_and(outer, cv2.bitwise_not(cv2.bitwise_or(near, halo)))
        if cv2.countNonZero(ring) >= 3:
            bg = np.array(cv2.mean(crop, mask=ring)[:3])
        else:
            bg = np.median(image[::4, ::4].reshape(-1, 3), axis=0)
        ref = np.array(cv2.mean(crop, mask=own)[:3]) - bg
        contrast = float(np.sqrt(ref @ ref))
        if contrast < max(cfg.min_contrast, 1e-6):
            return Rejection(name, Reason.LOW_CONTRAST, side, f"|c - bg| = {contrast:.1f} DN", column, side)
        cropf = crop.astype(np.float32)
        if cfg.max_foreign_dn is not None:
            # blends of the (shaded) ball with the background lie in the colour plane spanned
            # by bg and the ball colour; pixels off that plane around the ball are something
            # else (a far ball too faint to threshold, another object) that would bias it
            normal = np.cross(bg, ref + bg)
            norm = float(np.sqrt(normal @ normal))
            if norm > 1e-3 * float(np.sqrt(bg @ bg)) * float(np.sqrt((ref + bg) @ (ref + bg))):
                dev = cv2.transform(cropf, (normal / norm).reshape(1, 3).astype(np.float32))
                off = float(np.abs(dev[(outer > 0) & (own == 0) & (halo == 0)]).max(initial=0.0))
                if off > cfg.max_foreign_dn:
                    return Rejection(name, Reason.OCCLUDED, side,
                                     f"foreign colour next to the ball ({off:.0f} DN off its plane)", column, side)
        gain = ref / (contrast * contrast)
        wts = cv2.transform(cropf, gain.reshape(1, 3).astype(np.float32))
        wts -= np.float32(bg @ gain)
        wts *= near  # the blob and its 1-px border only
        mom = cv2.moments(wts)
        total = mom["m00"]
        if not total > 0.5:
            return Rejection(name, Reason.LOW_CONTRAST, side, f"coverage {total:.2f} px", column, side)
        u = X0 + mom["m10"] / total
        v = Y0 + mom["m01"] / total
        return (u, v, area)


def _combine(name, left, right):
    """The one rejection of colour ``name`` whose left and/or right image result
    (``(u, v, area)`` or a Rejection) is a Rejection: one reason for both images becomes
    side ``"both"``; a ball located in either image keeps where (left image first)."""
    if isinstance(left, Rejection) and isinstance(right, Rejection):
        out = Rejection(name, left.reason, "both", left.message) if left.reason == right.reason else left
        for r in (left, right):
            if r.seen_in:
                return out.seen_at(r.column_px, r.seen_in)
        return out
    if isinstance(left, Rejection):
        return left if left.seen_in else left.seen_at(right[0], "right")
    return right if right.seen_in else right.seen_at(left[0], "left")
