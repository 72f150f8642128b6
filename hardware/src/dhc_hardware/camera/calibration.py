"""Stereo calibration: load/save, validate, rectify, scale to downsampled images.

Two file formats are read and written:

* ROS ``camera_calibration`` / ``camera_info_manager`` YAML, one file per camera
  (``image_width``, ``image_height``, ``camera_name``, ``camera_matrix``,
  ``distortion_model``, ``distortion_coefficients``, ``rectification_matrix``,
  ``projection_matrix``). The left→right extrinsics are recovered from the
  rectification: ``R = R2^T R1`` and ``T = R2^T t`` with
  ``t = (P2[0,3] / fx, P2[1,3] / fy, P2[2,3])``; the baseline is ``B = -P2[0,3] / fx``
  (REP 104: the right camera's ``Tx = -fx B``).
* OpenCV ``cv2.FileStorage`` YAML/XML as written after ``cv2.stereoCalibrate``:
  ``M1, D1, M2, D2, R, T`` and the image size (``image_width`` + ``image_height``, or
  ``image_size`` / ``imageSize`` = ``[width, height]``), optionally ``R1, R2, P1, P2, Q``
  (the OpenCV ``stereo_calib`` sample writes intrinsics and extrinsics to two files:
  pass both).

Conventions: ``R, T`` map left-camera coordinates to right-camera coordinates
(``x_R = R x_L + T``, the ``cv2.stereoCalibrate`` convention), so a horizontal rig has
``T ≈ (-B, 0, 0)``. Pixel coordinates have their origin at the centre of the top-left
pixel. Lengths are in the unit of ``T`` (metres on the robots).

Downsampling (the paper's factor 24, 1280×1024 → 54×43): the output has
``ceil(width / f) × ceil(height / f)`` pixels, each the mean of an ``f × f`` block of the
input; the input is edge-replicated up to a multiple of ``f`` first, so the last column
and row average the valid pixels of their partial block with replicated edge pixels.
The scale is then exactly ``1 / f`` on both axes (square pixels are preserved, eq. 19
still holds) and a full-resolution pixel coordinate ``u`` maps to ``(u + 0.5) / f - 0.5``;
:meth:`StereoCalibration.scaled` applies the same map to ``K`` and ``P``.
"""
import dataclasses
import functools
import logging
import math
import pathlib

import cv2
import numpy as np
import yaml

from planner_core.stereo import StereoCamera

from ..errors import HardwareConfigError

logger = logging.getLogger(__name__)

#: ROS distortion models supported, with their number of coefficients.
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}
_ROTATION_TOL = 1e-4
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)


def config_error(field, message, source=None):
    """A :class:`HardwareConfigError` naming ``field`` (also stored as ``err.field``)."""
    prefix = f"{source}: " if source else ""
    err = HardwareConfigError(f"{prefix}{field}: {message}")
    err.field = field
    return err


def downsampled_size(width, height, factor):
    """Size ``(ceil(width / factor), ceil(height / factor))`` of a downsampled image, px."""
    factor = _check_factor(factor)
    return math.ceil(width / factor), math.ceil(height / factor)


def downsample_image(image, factor):
    """Block-average ``image`` by an integer ``factor`` (module docstring: edge handling).

    Parameters
    ----------
    image : ndarray, shape ``(h, w)`` or ``(h, w, c)``
    factor : int
        1 returns the image unchanged.

    Returns
    -------
    ndarray, shape ``(ceil(h / factor), ceil(w / factor)[, c])``, dtype of ``image``
    """
    factor = _check_factor(factor)
    if factor == 1:
        return image
    h, w = image.shape[:2]
    out_w, out_h = downsampled_size(w, h, factor)
    pad_r, pad_b = out_w * factor - w, out_h * factor - h
    if pad_r or pad_b:
        image = cv2.copyMakeBorder(image, 0, pad_b, 0, pad_r, cv2.BORDER_REPLICATE)
    return cv2.resize(image, (out_w, out_h), interpolation=cv2.INTER_AREA)


def _check_factor(factor):
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise config_error("downsample", f"must be a positive integer, got {factor!r}")
    return int(factor)


def _matrix(value, shape, field, source=None):
    """Validated float64 read-only copy of ``value`` with ``shape``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise config_error(field, f"not a numeric matrix ({exc})", source) from None
    vector = len(shape) == 1 or 1 in shape
    flat = arr.ndim == 1 or (arr.ndim == 2 and 1 in arr.shape)
    if vector and flat and arr.size == int(np.prod(shape)):
        arr = arr.reshape(shape)  # vectors may come as (n,), (1, n) or (n, 1)
    if arr.shape != shape:
        raise config_error(field, f"expected shape {shape}, got {arr.shape}", source)
    if not np.all(np.isfinite(arr)):
        raise config_error(field, "contains NaN or infinite values", source)
    arr.setflags(write=False)
    return arr


def _check_camera_matrix(k, field, source=None):
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise config_error(field, f"focal lengths must be positive, got {k[0, 0]}, {k[1, 1]}",
                           source)
    if not np.allclose(k[2], [0.0, 0.0, 1.0]) or k[1, 0] != 0.0:
        raise config_error(field, "last row must be [0, 0, 1] and K[1,0] = 0", source)


def _check_rotation(r, field, source=None):
    err = np.abs(r @ r.T - np.eye(3)).max()
    if err > _ROTATION_TOL or np.linalg.det(r) < 0:
        raise config_error(field, f"not a rotation matrix (|R R^T - I| = {err:.2g})", source)


def _distortion(value, field, source=None):
    try:
        d = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise config_error(field, f"not numeric ({exc})", source) from None
    if d.size == 4:
        d = np.append(d, 0.0)  # OpenCV's (k1, k2, p1, p2) is plumb_bob with k3 = 0
    if d.size not in (5, 8):
        raise config_error(field, f"expected 4, 5 or 8 coefficients, got {d.size}", source)
    return _matrix(d, (d.size,), field, source)


def _q_matrix(p1, p2):
    """Disparity-to-depth matrix of a rectified pair (as ``cv2.stereoRectify`` builds it)."""
    f, cx, cy = p1[0, 0], p1[0, 2], p1[1, 2]
    tx = p2[0, 3] / p2[0, 0]
    return np.array([[1.0, 0.0, 0.0, -cx],
                     [0.0, 1.0, 0.0, -cy],
                     [0.0, 0.0, 0.0, f],
                     [0.0, 0.0, -1.0 / tx, (cx - p2[0, 2]) / tx]])


@dataclasses.dataclass(frozen=True, eq=False)
class StereoCalibration:
    """Intrinsics, distortion, extrinsics and rectification of a stereo pair.

    Parameters
    ----------
    K1, K2 : ndarray, shape ``(3, 3)``
        Camera matrices of the left and right cameras, px.
    D1, D2 : ndarray, shape ``(5,)`` or ``(8,)``
        Distortion coefficients (OpenCV order; plumb_bob or rational_polynomial).
    R : ndarray, shape ``(3, 3)``
        Rotation from left-camera to right-camera coordinates.
    T : ndarray, shape ``(3,)``
        Translation of the same transform (``x_R = R x_L + T``), length unit.
    size : tuple of int
        ``(width, height)`` of both images, px.
    R1, R2 : ndarray, shape ``(3, 3)``, optional
        Rectifying rotations. ``R1, R2, P1, P2`` are computed with ``cv2.stereoRectify``
        (``CALIB_ZERO_DISPARITY``, ``alpha``) unless all four are given.
    P1, P2 : ndarray, shape ``(3, 4)``, optional
        Projection matrices of the rectified pair, px; ``P2[0, 3] = -fx B``.
    Q : ndarray, shape ``(4, 4)``, optional
        Disparity-to-depth matrix (computed from ``P1, P2`` if not given).
    alpha : float
        ``cv2.stereoRectify`` free scaling (0: only valid pixels, 1: all source pixels).
    names : tuple of str
        Camera names written to ROS files.
    """

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    size: tuple
    R1: np.ndarray = None
    R2: np.ndarray = None
    P1: np.ndarray = None
    P2: np.ndarray = None
    Q: np.ndarray = None
    alpha: float = 0.0
    names: tuple = ("left", "right")

    def __post_init__(self):
        put = functools.partial(object.__setattr__, self)
        try:
            width, height = (int(v) for v in self.size)
        except (TypeError, ValueError):
            raise config_error("size", f"expected (width, height), got {self.size!r}") from None
        if width <= 0 or height <= 0 or tuple(self.size) != (width, height):
            raise config_error("size", f"must be two positive integers, got {self.size!r}")
        put("size", (width, height))
        for name in ("K1", "K2"):
            put(name, _matrix(getattr(self, name), (3, 3), name))
            _check_camera_matrix(getattr(self, name), name)
        for name in ("D1", "D2"):
            put(name, _distortion(getattr(self, name), name))
        put("R", _matrix(self.R, (3, 3), "R"))
        _check_rotation(self.R, "R")
        put("T", _matrix(self.T, (3,), "T"))
        if not np.linalg.norm(self.T) > 0:
            raise config_error("T", "baseline must be non-zero")
        rect = (self.R1, self.R2, self.P1, self.P2)
        if any(v is None for v in rect):
            rect = cv2.stereoRectify(self.K1, self.D1, self.K2, self.D2, self.size, self.R,
                                     self.T.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY,
                                     alpha=float(self.alpha))[:4]
        for name, value, shape in zip(("R1", "R2", "P1", "P2"), rect,
                                      ((3, 3), (3, 3), (3, 4), (3, 4))):
            put(name, _matrix(value, shape, name))
        for name in ("R1", "R2"):
            _check_rotation(getattr(self, name), name)
        for name in ("P1", "P2"):
            _check_camera_matrix(getattr(self, name)[:, :3], name)
        if np.any(self.P1[:, 3] != 0.0):
            raise config_error("P1", "the left projection must have a zero last column")
        if not self.P2[0, 3] < 0.0:
            raise config_error("P2", f"Tx = P2[0,3] = -fx*B must be negative for the right "
                               f"camera of a horizontal pair, got {self.P2[0, 3]}")
        q = _q_matrix(self.P1, self.P2) if self.Q is None else self.Q
        put("Q", _matrix(q, (4, 4), "Q"))
        put("names", tuple(str(n) for n in self.names))

    # ------------------------------------------------------------------ properties
    @property
    def width(self):
        """Image width, px."""
        return self.size[0]

    @property
    def height(self):
        """Image height, px."""
        return self.size[1]

    @property
    def baseline(self):
        """Baseline ``B = -P2[0,3] / P2[0,0]`` of the rectified pair, length unit of ``T``."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    @property
    def distortion_model(self):
        """ROS distortion model name of ``D1`` (``plumb_bob`` or ``rational_polynomial``)."""
        return "plumb_bob" if self.D1.size == 5 else "rational_polynomial"

    def _cameras(self):
        """``(K, D, R_rect, P)`` of the left and right cameras."""
        return ((self.K1, self.D1, self.R1, self.P1), (self.K2, self.D2, self.R2, self.P2))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def ideal(cls, width, height, fov_deg, baseline):
        """Distortion-free, already rectified pair with horizontal field of view ``fov_deg``.

        Focal length ``(width / 2) / tan(fov / 2)`` px, principal point at the image centre
        ``((width - 1) / 2, (height - 1) / 2)``, as :meth:`StereoCamera.from_fov`.
        """
        if not 0.0 < fov_deg < 180.0:
            raise config_error("fov_deg", f"must be in (0, 180), got {fov_deg!r}")
        if not (np.isfinite(baseline) and baseline > 0):
            raise config_error("baseline", f"must be positive, got {baseline!r}")
        f = (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        k = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        p1 = np.hstack([k, np.zeros((3, 1))])
        p2 = p1.copy()
        p2[0, 3] = -f * baseline
        eye, zero_d = np.eye(3), np.zeros(5)
        return cls(K1=k, D1=zero_d, K2=k, D2=zero_d, R=eye, T=[-baseline, 0.0, 0.0],
                   size=(width, height), R1=eye, R2=eye, P1=p1, P2=p2)

    @classmethod
    def from_ros_yaml(cls, left_path, right_path):
        """Load a pair of ROS ``camera_info`` YAML files (module docstring)."""
        return cls._from_ros_cameras(_read_ros_yaml(left_path), _read_ros_yaml(right_path), left_path, right_path)

    @classmethod
    def from_camera_info(cls, left, right, source="camera_info"):
        """The pair described by two ``sensor_msgs/CameraInfo`` messages (as published with the images).

        Parameters
        ----------
        left, right : object
            Messages (rclpy or decoded from a bag) or dicts with ``height``, ``width``,
            ``distortion_model``, ``d``, ``k`` (9), ``r`` (9) and ``p`` (12).
        source : str
            Named in errors (e.g. the topic).

        Raises
        ------
        CalibrationError
            The same checks as :meth:`from_ros_yaml` (sizes, matrices, Tx < 0 on the right).
        """
        cams = []
        for side, msg in (("left", left), ("right", right)):
            get = msg.get if isinstance(msg, dict) else (lambda k, m=msg: getattr(m, k))
            try:
                doc = {"image_width": int(get("width")), "image_height": int(get("height")),
                       "camera_name": side, "distortion_model": str(get("distortion_model")),
                       "distortion_coefficients": _flat("d", get("d")), "camera_matrix": _flat("k", get("k"), 3, 3),
                       "rectification_matrix": _flat("r", get("r"), 3, 3),
                       "projection_matrix": _flat("p", get("p"), 3, 4)}
            except (AttributeError, KeyError, TypeError, ValueError) as exc:
                raise config_error("camera_info", f"not a CameraInfo ({exc!r})", f"{source} ({side})") from None
            cams.append(_parse_ros_doc(doc, f"{source} ({side})", side))
        return cls._from_ros_cameras(cams[0], cams[1], f"{source} (left)", f"{source} (right)")

    @classmethod
    def _from_ros_cameras(cls, left, right, left_path, right_path):
        if left["size"] != right["size"]:
            raise config_error("image_width", f"left is {left['size']}, right is {right['size']}",
                               str(right_path))
        p2 = right["P"]
        if not p2[0, 3] < 0:
            raise config_error("projection_matrix",
                               f"the right camera needs Tx = P[0,3] = -fx*B < 0 (got {p2[0, 3]}):"
                               " are left and right swapped?", str(right_path))
        if np.any(left["P"][:, 3] != 0):
            raise config_error("projection_matrix", "the left camera's P must have a zero last "
                               "column", str(left_path))
        t_rect = np.array([p2[0, 3] / p2[0, 0], p2[1, 3] / p2[1, 1], p2[2, 3]])
        r1, r2 = left["R"], right["R"]
        return cls(K1=left["K"], D1=left["D"], K2=right["K"], D2=right["D"], R=r2.T @ r1,
                   T=r2.T @ t_rect, size=left["size"], R1=r1, R2=r2, P1=left["P"], P2=p2,
                   names=(left["name"], right["name"]))

    @classmethod
    def from_opencv(cls, path, extrinsics_path=None):
        """Load OpenCV ``FileStorage`` YAML/XML (one file, or intrinsics + extrinsics)."""
        nodes = {}
        for p in [path] + ([extrinsics_path] if extrinsics_path is not None else []):
            nodes.update(_read_file_storage(p))
        src = str(path)
        for key in ("M1", "D1", "M2", "D2", "R", "T"):
            if key not in nodes:
                raise config_error(key, "missing", src)
        if "image_width" in nodes or "image_height" in nodes:
            size = [nodes.get("image_width"), nodes.get("image_height")]
            if None in size:
                raise config_error("image_height" if size[1] is None else "image_width",
                                   "missing", src)
        elif "image_size" in nodes or "imageSize" in nodes:
            size = nodes.get("image_size", nodes.get("imageSize"))
        else:
            raise config_error("image_size", "missing (image_width/image_height or image_size)",
                               src)
        size = np.array(size, dtype=float).ravel()
        if size.size != 2 or not np.all(np.isfinite(size)) or np.any(size != np.round(size)):
            raise config_error("image_size", f"expected [width, height] integers, got {size}", src)
        rect = {k: nodes[k] for k in ("R1", "R2", "P1", "P2", "Q") if k in nodes}
        if len(rect.keys() & {"R1", "R2", "P1", "P2"}) < 4:
            rect = {}
        try:
            return cls(K1=nodes["M1"], D1=nodes["D1"], K2=nodes["M2"], D2=nodes["D2"],
                       R=nodes["R"], T=nodes["T"], size=tuple(int(v) for v in size), **rect)
        except HardwareConfigError as exc:  # name the file's key and the file
            field = getattr(exc, "field", "file")
            field = {"K1": "M1", "K2": "M2", "size": "image_size"}.get(field, field)
            message = str(exc).split(": ", 1)[-1]
            raise config_error(field, message, " + ".join(
                str(p) for p in (path, extrinsics_path) if p is not None)) from None

    # ------------------------------------------------------------------ writers
    def save_ros_yaml(self, directory, left_name=None, right_name=None):
        """Write ``<left>.yaml`` and ``<right>.yaml`` in ROS ``camera_calibration`` format.

        Returns
        -------
        tuple of pathlib.Path
            The left and right file paths.
        """
        names = (left_name or self.names[0], right_name or self.names[1])
        stems = [pathlib.Path(n).name for n in names]
        if not all(stems) or stems[0] == stems[1]:
            raise config_error("names", f"need two distinct camera names, got {names}")
        directory = pathlib.Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        paths = []
        for info, name, stem in zip(self.to_camera_info_dicts(), names, stems):
            doc = {
                "image_width": info["width"], "image_height": info["height"], "camera_name": name,
                "camera_matrix": {"rows": 3, "cols": 3, "data": info["k"]},
                "distortion_model": info["distortion_model"],
                "distortion_coefficients": {"rows": 1, "cols": len(info["d"]), "data": info["d"]},
                "rectification_matrix": {"rows": 3, "cols": 3, "data": info["r"]},
                "projection_matrix": {"rows": 3, "cols": 4, "data": info["p"]},
            }
            path = directory / f"{stem}.yaml"
            path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
            paths.append(path)
        return tuple(paths)

    def save_opencv(self, path):
        """Write ``M1, D1, M2, D2, R, T, R1, R2, P1, P2, Q`` and the size with ``cv2.FileStorage``.

        The extension chooses the format (``.yaml``/``.yml`` or ``.xml``).
        """
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise config_error("path", f"cannot write {path}")
        try:
            fs.write("image_width", self.width)
            fs.write("image_height", self.height)
            for key, value in (("M1", self.K1), ("D1", self.D1), ("M2", self.K2), ("D2", self.D2),
                               ("R", self.R), ("T", self.T), ("R1", self.R1), ("R2", self.R2),
                               ("P1", self.P1), ("P2", self.P2), ("Q", self.Q)):
                if key == "T":
                    value = value.reshape(3, 1)  # OpenCV writes T as a column, D as a row
                fs.write(key, np.atleast_2d(value))
        finally:
            fs.release()

    def to_camera_info_dicts(self):
        """``sensor_msgs/CameraInfo`` fields (header excluded) of the left and right cameras.

        Returns
        -------
        tuple of dict
            Keys ``height, width, distortion_model, d, k, r, p, binning_x, binning_y, roi``
            (``roi``: dict ``x_offset, y_offset, height, width, do_rectify``); matrices as flat
            row-major lists of float. REP 104: right ``p[3] = -fx * B``.
        """
        infos = []
        for k, d, r, p in self._cameras():
            infos.append({
                "height": self.height, "width": self.width,
                "distortion_model": "plumb_bob" if d.size == 5 else "rational_polynomial",
                "d": [float(v) for v in d], "k": [float(v) for v in k.ravel()],
                "r": [float(v) for v in r.ravel()], "p": [float(v) for v in p.ravel()],
                "binning_x": 0, "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
            })
        return tuple(infos)

    # ------------------------------------------------------------------ geometry
    def scaled(self, factor):
        """Calibration of the images downsampled by ``factor`` (:func:`downsample_image`).

        ``K`` and ``P`` scale by exactly ``1 / factor`` about the pixel-centre convention
        (``c' = (c + 0.5) / factor - 0.5``); distortion, rotations, ``T`` and the baseline
        are unchanged; the size becomes :func:`downsampled_size`.
        """
        factor = _check_factor(factor)
        s = np.diag([1.0 / factor, 1.0 / factor, 1.0])
        shift = np.array([[0.0, 0.0, 0.5 / factor - 0.5], [0.0, 0.0, 0.5 / factor - 0.5],
                          [0.0, 0.0, 0.0]])

        def scale(m):
            return s @ m + shift @ m

        return dataclasses.replace(
            self, K1=scale(self.K1), K2=scale(self.K2), P1=scale(self.P1), P2=scale(self.P2),
            size=downsampled_size(self.width, self.height, factor), Q=None)

    def rectified_camera(self, min_disparity_px=0.5):
        """The rectified pair as a :class:`planner_core.stereo.StereoCamera` (eq. 19 inputs).

        Raises
        ------
        HardwareConfigError
            If the rectified pixels are not square or the two principal points differ
            (eq. 19 needs one focal length and ``CALIB_ZERO_DISPARITY``).
        """
        f = self.P1[0, 0]
        tol = 1e-6 * f
        if max(abs(self.P1[1, 1] - f), abs(self.P2[0, 0] - f), abs(self.P2[1, 1] - f)) > tol:
            raise config_error("P2", "rectified focal lengths differ between axes or cameras")
        if abs(self.P2[0, 2] - self.P1[0, 2]) > 1e-6 or abs(self.P2[1, 2] - self.P1[1, 2]) > 1e-6:
            raise config_error("P2", "rectified principal points differ (rectify with "
                               "CALIB_ZERO_DISPARITY)")
        return StereoCamera(width=self.width, height=self.height, focal_px=float(f),
                            baseline=self.baseline, cx=float(self.P1[0, 2]),
                            cy=float(self.P1[1, 2]), min_disparity_px=min_disparity_px)

    @functools.cached_property
    def _maps(self):
        maps = []
        for k, d, r, p in self._cameras():
            maps.append(cv2.initUndistortRectifyMap(k, d, r, p[:, :3], self.size, cv2.CV_32FC1))
        return tuple(maps)

    def rectify_maps(self):
        """``((map_x1, map_y1), (map_x2, map_y2))``, float32 ``(height, width)``, cached."""
        return self._maps

    def rectify(self, frame):
        """Undistort and rectify a pair (``StereoFrame`` or ``(left, right)``) with bilinear remap.

        Returns
        -------
        left_rect, right_rect : ndarray, same shapes and dtypes as the inputs
        """
        left, right = (frame.left, frame.right) if hasattr(frame, "left") else frame
        for name, img in (("left", left), ("right", right)):
            if img.shape[1::-1] != self.size:
                raise config_error("size", f"{name} image is {img.shape[1]}x{img.shape[0]}, "
                                   f"calibration is {self.width}x{self.height}")
        (m1x, m1y), (m2x, m2y) = self._maps
        return (cv2.remap(left, m1x, m1y, cv2.INTER_LINEAR),
                cv2.remap(right, m2x, m2y, cv2.INTER_LINEAR))

    def rectify_points(self, left_px, right_px):
        """Rectified pixel coordinates of raw (distorted) pixel coordinates.

        Parameters
        ----------
        left_px, right_px : array_like, shape ``(n, 2)``
            ``(u, v)`` in the raw left/right images, px.

        Returns
        -------
        left_rect, right_rect : ndarray, shape ``(n, 2)``
            Coordinates in the rectified images, px (undistortion iterated to convergence).
        """
        out = []
        for pts, k, d, r, p in ((left_px, self.K1, self.D1, self.R1, self.P1),
                                (right_px, self.K2, self.D2, self.R2, self.P2)):
            pts = np.asarray(pts, dtype=np.float64).reshape(-1, 1, 2)
            out.append(cv2.undistortPoints(pts, k, d, R=r, P=p,
                                           criteria=_UNDISTORT_CRITERIA).reshape(-1, 2))
        return out[0], out[1]

    def pixel_tuples(self, left_px, right_px):
        """Centred ``[xL, xR, y]`` tuples (planner_core convention) from raw pixel coordinates.

        Returns
        -------
        ndarray, shape ``(n, 3)``
            ``xL, xR`` relative to the rectified principal point of their image, ``y`` the
            mean of the two rectified rows relative to the left one, px.
        """
        lr, rr = self.rectify_points(left_px, right_px)
        cx, cy = self.P1[0, 2], self.P1[1, 2]
        return np.stack([lr[:, 0] - cx, rr[:, 0] - self.P2[0, 2],
                         0.5 * (lr[:, 1] + rr[:, 1]) - cy], axis=-1)


# ---------------------------------------------------------------------- file readers
def _flat(key, values, rows=1, cols=None):
    data = [float(v) for v in values]
    return {"rows": rows, "cols": len(data) if cols is None else cols, "data": data}


def _read_ros_yaml(path):
    src = str(path)
    try:
        doc = yaml.safe_load(pathlib.Path(path).read_text())
    except OSError as exc:
        raise config_error("path", f"cannot read ({exc})", src) from None
    except yaml.YAMLError as exc:
        raise config_error("yaml", f"not valid YAML ({exc})", src) from None
    return _parse_ros_doc(doc, src, pathlib.Path(path).stem)


def _parse_ros_doc(doc, src, default_name):
    if not isinstance(doc, dict):
        raise config_error("yaml", "top level must be a mapping", src)
    for key in ("image_width", "image_height", "camera_matrix", "distortion_model",
                "distortion_coefficients", "rectification_matrix", "projection_matrix"):
        if key not in doc:
            raise config_error(key, "missing", src)
    size = []
    for key in ("image_width", "image_height"):
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise config_error(key, f"must be a positive integer, got {v!r}", src)
        size.append(v)
    model = doc["distortion_model"]
    if model not in DISTORTION_MODELS:
        raise config_error("distortion_model", f"unsupported {model!r} (supported: "
                           f"{', '.join(DISTORTION_MODELS)})", src)
    n_d = DISTORTION_MODELS[model]
    d = _ros_matrix(doc, "distortion_coefficients", (1, n_d), src).ravel()
    k = _ros_matrix(doc, "camera_matrix", (3, 3), src)
    _check_camera_matrix(k, "camera_matrix", src)
    r = _ros_matrix(doc, "rectification_matrix", (3, 3), src)
    _check_rotation(r, "rectification_matrix", src)
    p = _ros_matrix(doc, "projection_matrix", (3, 4), src)
    _check_camera_matrix(p[:, :3], "projection_matrix", src)
    return {"size": tuple(size), "K": k, "D": d, "R": r, "P": p,
            "name": str(doc.get("camera_name") or default_name)}


def _ros_matrix(doc, key, shape, src):
    node = doc[key]
    if not isinstance(node, dict) or not {"rows", "cols", "data"} <= node.keys():
        raise config_error(key, "expected a mapping with rows, cols and data", src)
    if (node["rows"], node["cols"]) != shape:
        raise config_error(key, f"expected {shape[0]}x{shape[1]}, got "
                           f"{node['rows']!r}x{node['cols']!r}", src)
    data = node["data"]
    if not isinstance(data, list) or len(data) != shape[0] * shape[1]:
        raise config_error(key, f"data must be a list of {shape[0] * shape[1]} numbers", src)
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in data):
        raise config_error(key, "data must be numbers", src)
    return _matrix(np.reshape(data, shape), shape, key, src)


def _read_file_storage(path):
    src = str(path)
    if not pathlib.Path(path).is_file():
        raise config_error("path", "no such file", src)
    try:
        fs = cv2.FileStorage(src, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # the binding wraps cv2.error in SystemError
        cause = exc.__cause__ if isinstance(exc.__cause__, cv2.error) else exc
        raise config_error("file", f"not an OpenCV FileStorage file ({cause})", src) from None
    if not fs.isOpened():
        raise config_error("file", "not an OpenCV FileStorage file", src)
    nodes = {}
    try:
        root = fs.root()
        for key in root.keys():
            node = fs.getNode(key)
            if node.isInt() or node.isReal():
                nodes[key] = node.real()
            elif node.isSeq():
                nodes[key] = [node.at(i).real() for i in range(node.size())]
            elif node.isMap():
                mat = node.mat()
                if mat is None:
                    raise config_error(key, "not a matrix", src)
                nodes[key] = mat
    finally:
        fs.release()
    return nodes
