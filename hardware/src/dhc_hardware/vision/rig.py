"""Geometry of the stereo rig on its pan servo: robot pose + pan angle -> rig pose.

Frames
------
* **world**: fixed frame of the OptiTrack / fake world, z up (REP 103).
* **robot** (base): x forward, y left, z up (REP 103); the robot's planar pose is
  ``(x, y, theta)`` in the world, theta counter-clockwise from world x.
* **pan**: the robot frame rotated by the pan angle ``phi`` about the robot z axis
  (``phi = 0`` looks forward, positive turns left), optionally pitched down by the
  mount's fixed ``tilt``.
* **rig** (optical, as in :mod:`planner_core.stereo`): z forward along the optical
  axis, x right, y down, origin at the middle of the baseline.

A :class:`RigPose` holds the rig-to-world rotation ``T`` and the rig origin ``t`` in
the world, so ``p_world = T @ p_rig + t`` (the ``T`` and ``t`` of Appendix A).
"""
from dataclasses import dataclass

import numpy as np
from planner_core.stereo import StereoCamera, look_at_rotation

from ..errors import HardwareConfigError

#: Ping-pong ball radius, m (40 mm diameter).
BALL_RADIUS_M = 0.02
#: Native Flea3 resolution of the paper's rigs, px.
PAPER_FULL_RESOLUTION = (1280, 1024)
#: Downsampling rate of §VII (1280x1024 -> 54x43).
PAPER_DOWNSAMPLE = 24
#: Horizontal field of view assumed for the Flea3 lenses, deg (not given in the paper).
PAPER_FOV_DEG = 60.0
#: Stereo baseline assumed for the rigs, m (not given in the paper).
PAPER_BASELINE_M = 0.12


def _rotation_body_to_optical():
    # Columns: optical x (right) = -y_body, optical y (down) = -z_body, optical z = x_body.
    rot = np.array([[0.0, 0.0, 1.0],
                    [-1.0, 0.0, 0.0],
                    [0.0, -1.0, 0.0]])
    rot.flags.writeable = False
    return rot


#: Rotation from the optical frame to a REP 103 body frame looking along its x axis.
R_BODY_OPTICAL = _rotation_body_to_optical()


def paper_camera(downsample=PAPER_DOWNSAMPLE, fov_deg=PAPER_FOV_DEG, baseline=PAPER_BASELINE_M,
                 min_disparity_px=0.5):
    """The rectified pair of §VII at a given downsampling rate.

    The native pair is ideal (principal point at the centre of the 1280x1024 image, focal
    length from ``fov_deg`` across 1280 px); block-averaging by ``downsample`` scales the
    focal length by ``1 / downsample`` and maps the principal point ``c`` to
    ``(c + 0.5) / downsample - 0.5`` (pixel-centre convention), the image becoming
    ``ceil(1280 / downsample) x ceil(1024 / downsample)`` (54x43, ``cx = 26.17``,
    ``cy = 20.83`` for the paper's rate 24). This is the camera of
    ``StereoCalibration.ideal(1280, 1024, fov_deg, baseline).scaled(downsample)``.

    Parameters
    ----------
    downsample : int
        Downsampling rate (1 = native 1280x1024).
    fov_deg : float
        Horizontal field of view of the native image, deg.
    baseline : float
        Stereo baseline, m.
    min_disparity_px : float
        Smallest disparity accepted as a measurement, px.

    Returns
    -------
    planner_core.stereo.StereoCamera
    """
    if not (isinstance(downsample, (int, np.integer)) and downsample >= 1):
        raise HardwareConfigError(f"camera.downsample: must be an integer >= 1, got {downsample!r}")
    if not (np.isfinite(fov_deg) and 0.0 < fov_deg < 180.0):
        raise HardwareConfigError(f"camera.fov_deg: must be in (0, 180), got {fov_deg!r}")
    full_w, full_h = PAPER_FULL_RESOLUTION
    focal_full = (full_w / 2.0) / np.tan(np.deg2rad(fov_deg) / 2.0)
    width = -(-full_w // downsample)
    height = -(-full_h // downsample)
    try:
        return StereoCamera(width=int(width), height=int(height),
                            focal_px=float(focal_full / downsample), baseline=float(baseline),
                            cx=(full_w / 2.0) / downsample - 0.5,
                            cy=(full_h / 2.0) / downsample - 0.5,
                            min_disparity_px=float(min_disparity_px))
    except ValueError as exc:
        raise HardwareConfigError(f"camera: {exc}") from exc


def _finite(name, value):
    value = float(value)
    if not np.isfinite(value):
        raise HardwareConfigError(f"{name}: must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class RigMount:
    """Where the rig sits on the robot.

    Parameters
    ----------
    height : float
        Height of the pan/tilt pivot (= rig origin when ``camera_offset`` is 0) above the
        floor, m.
    forward_offset : float
        Position of the pan axis ahead of the robot centre along robot x, m.
    camera_offset : float
        Position of the mid-baseline point ahead of the pan pivot along the panned
        (and tilted) forward axis, m.
    tilt : float
        Fixed pitch of the optical axis below the horizontal, rad (positive looks down).
    """

    height: float = 0.30
    forward_offset: float = 0.0
    camera_offset: float = 0.0
    tilt: float = 0.0

    def __post_init__(self):
        for name in ("height", "forward_offset", "camera_offset", "tilt"):
            object.__setattr__(self, name, _finite(f"mount.{name}", getattr(self, name)))
        if abs(self.tilt) >= np.pi / 2:
            raise HardwareConfigError(f"mount.tilt: must be within (-pi/2, pi/2), got {self.tilt!r}")


def _rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _readonly(array, shape, name):
    arr = np.array(array, dtype=float)
    if arr.shape != shape:
        raise HardwareConfigError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class RigPose:
    """Pose of the stereo rig in the world.

    Attributes
    ----------
    rotation : ndarray, shape ``(3, 3)``
        ``T``: rig (optical) frame to world rotation; columns are the rig axes in world.
    translation : ndarray, shape ``(3,)``
        ``t``: rig origin (mid-baseline) in the world, m.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "rotation", _readonly(self.rotation, (3, 3), "rig_pose.rotation"))
        object.__setattr__(self, "translation",
                           _readonly(self.translation, (3,), "rig_pose.translation"))

    @classmethod
    def from_robot(cls, x, y, theta, pan=0.0, mount=None):
        """Rig pose of a robot at planar pose ``(x, y, theta)`` with the servo at ``pan``.

        Parameters
        ----------
        x, y : float
            Robot position in the world, m.
        theta : float
            Robot heading, rad (counter-clockwise from world x).
        pan : float
            Servo pan angle about the robot z axis, rad (0 = forward, positive = left).
        mount : RigMount, optional

        Returns
        -------
        RigPose
        """
        mount = RigMount() if mount is None else mount
        r_world_pan = _rot_z(theta + pan) @ _rot_y(mount.tilt)
        rotation = r_world_pan @ R_BODY_OPTICAL
        pivot = np.array([x, y, 0.0]) + _rot_z(theta) @ np.array([mount.forward_offset, 0.0, 0.0])
        pivot[2] = mount.height
        translation = pivot + r_world_pan @ np.array([mount.camera_offset, 0.0, 0.0])
        return cls(rotation, translation)

    @classmethod
    def look_at(cls, position, target):
        """Rig at ``position`` whose optical axis points at ``target`` (no roll).

        Parameters
        ----------
        position, target : array_like, shape ``(3,)``
            World points, m.
        """
        return cls(look_at_rotation(position, target), position)

    def to_rig(self, points_world):
        """World points ``(..., 3)`` expressed in the rig frame: ``T^T (p - t)``."""
        return (np.asarray(points_world, dtype=float) - self.translation) @ self.rotation

    def to_world(self, points_rig):
        """Rig-frame points ``(..., 3)`` expressed in the world: ``T p + t``."""
        return np.asarray(points_rig, dtype=float) @ self.rotation.T + self.translation

    def camera_centres(self, baseline):
        """World positions of the left and right optical centres, shape ``(2, 3)``, m."""
        offsets = np.array([[-0.5 * baseline, 0.0, 0.0], [0.5 * baseline, 0.0, 0.0]])
        return self.to_world(offsets)

    def is_valid(self, tol=1e-6):
        """Whether ``T`` is a finite proper rotation and ``t`` finite (within ``tol``)."""
        rot, trans = self.rotation, self.translation
        if not (np.isfinite(rot).all() and np.isfinite(trans).all()):
            return False
        return bool(np.abs(rot.T @ rot - np.eye(3)).max() <= tol
                    and abs(np.linalg.det(rot) - 1.0) < tol)

    def as_dict(self):
        """Plain-list representation (for logs, YAML, NPZ)."""
        return {"rotation": self.rotation.tolist(), "translation": self.translation.tolist()}


def pan_link_transform(pan, mount=None):
    """``base_link -> pan_link`` at pan angle ``pan``: the pan link turns with the servo.

    The pan link's origin is the pan/tilt pivot (``forward_offset`` ahead of the robot
    centre, ``height`` above the floor); its axes are the robot's rotated by ``pan``
    about z (REP 103: x forward, z up). Composed with :func:`optical_frame_transforms`
    this is exactly :meth:`RigPose.from_robot` (``tests/unit/test_vision_rig.py``).

    Parameters
    ----------
    pan : float
        Servo pan angle, rad (0 = forward, positive = left).
    mount : RigMount, optional

    Returns
    -------
    rotation : ndarray, shape ``(3, 3)``
        Pan-link axes in base_link (``p_base = R p_pan + t``).
    translation : ndarray, shape ``(3,)``
        Pan-link origin in base_link, m.
    """
    mount = RigMount() if mount is None else mount
    pan = _finite("pan", pan)
    return _rot_z(pan), np.array([mount.forward_offset, 0.0, mount.height])


def optical_frame_transforms(mount=None, baseline=PAPER_BASELINE_M, left_rectification=None,
                             right_rectification=None):
    """``pan_link -> left optical frame`` and ``pan_link -> right optical frame`` (fixed).

    The rig (rectified, mid-baseline) frame sits ``camera_offset`` ahead of the pivot
    along the tilted forward axis, pitched down by ``tilt``, with optical axes (x right,
    y down, z forward). The rectified left and right cameras are ``baseline / 2`` left and
    right of its origin; each camera's own (unrectified) optical frame, the frame of its
    ``sensor_msgs/CameraInfo``, is the rectified one rotated back by the camera's
    rectification ``R`` (CameraInfo ``r``: ``x_rect = R x_camera``). So the right optical
    frame is at ``R_left^T (baseline, 0, 0)`` in the left one, which is what the right
    camera's ``P[0, 3] = -fx * baseline`` says (REP 104).

    Parameters
    ----------
    mount : RigMount, optional
    baseline : float
        Stereo baseline, m (``-P_right[0, 3] / P_right[0, 0]``).
    left_rectification, right_rectification : array_like, shape ``(3, 3)``, optional
        Rectification rotations of the cameras (identity for an ideal pair).

    Returns
    -------
    tuple of (rotation, translation)
        For the left and the right optical frame: axes (``(3, 3)``) and origin (``(3,)``,
        m) in the pan link.
    """
    mount = RigMount() if mount is None else mount
    baseline = _finite("baseline", baseline)
    if not baseline > 0.0:
        raise HardwareConfigError(f"baseline: must be positive, got {baseline!r}")
    r_pan_rig = _rot_y(mount.tilt) @ R_BODY_OPTICAL
    t_pan_rig = _rot_y(mount.tilt) @ np.array([mount.camera_offset, 0.0, 0.0])
    out = []
    for rect, x in ((left_rectification, -0.5 * baseline), (right_rectification, 0.5 * baseline)):
        rect = np.eye(3) if rect is None else _readonly(rect, (3, 3), "rectification")
        if not (np.abs(rect.T @ rect - np.eye(3)).max() <= 1e-6 and np.linalg.det(rect) > 0):
            raise HardwareConfigError("rectification: not a rotation matrix")
        out.append((r_pan_rig @ rect, t_pan_rig + r_pan_rig @ np.array([x, 0.0, 0.0])))
    return tuple(out)


def rig_pose(x, y, theta, pan=0.0, mount=None):
    """Shorthand for :meth:`RigPose.from_robot`."""
    return RigPose.from_robot(x, y, theta, pan, mount)


def wrap_angle(angle):
    """Wrap an angle to ``[-pi, pi)``, rad."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def pan_towards(x, y, theta, target, mount=None):
    """Pan angle that turns the optical axis towards ``target`` (in azimuth).

    Exact for any mount (the rig origin lies on the panned forward ray from the pan
    axis); the elevation of the target is not compensated (the servo only pans).

    Parameters
    ----------
    x, y, theta : float
        Robot planar pose (m, m, rad).
    target : array_like, shape ``(2,)`` or ``(3,)``
        World point, m.
    mount : RigMount, optional

    Returns
    -------
    float
        Pan angle in ``[-pi, pi)``, rad.
    """
    mount = RigMount() if mount is None else mount
    target = np.asarray(target, dtype=float)
    axis = np.array([x, y]) + mount.forward_offset * np.array([np.cos(theta), np.sin(theta)])
    delta = target[:2] - axis
    if not np.all(np.isfinite(delta)) or np.hypot(*delta) == 0.0:
        raise HardwareConfigError("pan_towards.target: must be finite and off the pan axis")
    return float(wrap_angle(np.arctan2(delta[1], delta[0]) - theta))
