"""dhc_hardware.vision.rig: robot pose + pan angle -> rig-to-world T, t (REP 103)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from planner_core.stereo import look_at_rotation, project

from dhc_hardware.errors import HardwareConfigError
from dhc_hardware.vision.rig import (R_BODY_OPTICAL, RigMount, RigPose, pan_towards,
                                     paper_camera, rig_pose, wrap_angle)

angles = st.floats(-np.pi, np.pi)
coords = st.floats(-3.0, 3.0)


def test_paper_camera_is_54x43_with_scaled_focal_length():
    cam = paper_camera()
    assert (cam.width, cam.height) == (54, 43)
    # 1280 px over 60 deg: f = 640 / tan(30 deg) = 1108.51 px, / 24 = 46.188 px
    assert cam.focal_px == pytest.approx(640.0 / np.tan(np.deg2rad(30.0)) / 24.0, rel=1e-12)
    assert cam.focal_px == pytest.approx(46.188, abs=1e-3)
    assert cam.baseline == 0.12
    # block averaging by 24: native centre 639.5 -> (639.5 + 0.5) / 24 - 0.5
    assert cam.cx == pytest.approx(640 / 24 - 0.5) and cam.cy == pytest.approx(512 / 24 - 0.5)
    full = paper_camera(1)
    assert (full.width, full.height) == (1280, 1024)
    assert (full.cx, full.cy) == (639.5, 511.5)
    assert full.focal_px == pytest.approx(1108.513, abs=1e-3)


def test_paper_camera_is_the_scaled_ideal_calibration():
    from dhc_hardware.camera.calibration import StereoCalibration
    for ds in (1, 8, 24):
        want = StereoCalibration.ideal(1280, 1024, 60.0, 0.12).scaled(ds).rectified_camera()
        got = paper_camera(ds)
        assert (got.width, got.height) == (want.width, want.height)
        for key in ("focal_px", "baseline", "cx", "cy"):
            assert getattr(got, key) == pytest.approx(getattr(want, key), abs=1e-9)


@pytest.mark.parametrize("kwargs", [{"downsample": 0}, {"downsample": 2.5}, {"fov_deg": 0.0},
                                    {"fov_deg": 180.0}, {"baseline": -0.1}])
def test_paper_camera_rejects_bad_parameters(kwargs):
    with pytest.raises(HardwareConfigError):
        paper_camera(**kwargs)


def test_body_to_optical_rotation_maps_axes():
    # optical z (forward) = body x, optical x (right) = body -y, optical y (down) = body -z
    np.testing.assert_array_equal(R_BODY_OPTICAL @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_array_equal(R_BODY_OPTICAL @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_array_equal(R_BODY_OPTICAL @ [0, 1, 0], [0, 0, -1])
    assert not R_BODY_OPTICAL.flags.writeable


def test_robot_at_origin_looking_forward():
    pose = RigPose.from_robot(0.0, 0.0, 0.0, 0.0, RigMount(height=0.3))
    np.testing.assert_allclose(pose.rotation, R_BODY_OPTICAL, atol=1e-15)
    np.testing.assert_allclose(pose.translation, [0.0, 0.0, 0.3])
    # a point 0.5 m ahead at rig height is on the optical axis
    np.testing.assert_allclose(pose.to_rig([0.5, 0.0, 0.3]), [0.0, 0.0, 0.5], atol=1e-15)
    # a point to the robot's left (world +y) appears left in the image (x < 0), above is y < 0
    assert pose.to_rig([0.5, 0.1, 0.3])[0] == pytest.approx(-0.1)
    assert pose.to_rig([0.5, 0.0, 0.4])[1] == pytest.approx(-0.1)


def test_heading_and_pan_add_up():
    mount = RigMount(height=0.25)
    a = RigPose.from_robot(1.0, 2.0, np.pi / 2, 0.0, mount)
    b = RigPose.from_robot(1.0, 2.0, 0.0, np.pi / 2, mount)
    c = RigPose.from_robot(1.0, 2.0, np.pi / 4, np.pi / 4, mount)
    for p in (a, b, c):
        np.testing.assert_allclose(p.rotation[:, 2], [0.0, 1.0, 0.0], atol=1e-15)  # looks along +y
        np.testing.assert_allclose(p.rotation[:, 0], [1.0, 0.0, 0.0], atol=1e-15)  # right = +x
        np.testing.assert_allclose(p.translation, [1.0, 2.0, 0.25])


def test_mount_offsets_and_tilt():
    mount = RigMount(height=0.3, forward_offset=0.1, camera_offset=0.05, tilt=np.deg2rad(10))
    pose = RigPose.from_robot(1.0, -1.0, np.pi / 2, -np.pi / 2, mount)   # robot faces +y, pans right
    # pan axis 0.1 m ahead of the robot (along +y), camera 0.05 m further along the panned
    # and tilted axis (world +x, 10 deg down)
    t, s = np.cos(np.deg2rad(10)), np.sin(np.deg2rad(10))
    np.testing.assert_allclose(pose.translation, [1.0 + 0.05 * t, -0.9, 0.3 - 0.05 * s], atol=1e-15)
    np.testing.assert_allclose(pose.rotation[:, 2], [t, 0.0, -s], atol=1e-15)   # looks down
    np.testing.assert_allclose(pose.rotation[:, 0], [0.0, -1.0, 0.0], atol=1e-15)  # horizontal


@pytest.mark.parametrize("field,value", [("height", np.nan), ("tilt", 2.0), ("forward_offset", np.inf)])
def test_mount_validation_names_the_field(field, value):
    with pytest.raises(HardwareConfigError, match=f"mount.{field}"):
        RigMount(**{field: value})


@settings(max_examples=60, deadline=None)
@given(coords, coords, angles, angles, st.floats(-0.5, 0.5))
def test_rig_rotation_is_proper_and_transforms_invert(x, y, theta, pan, tilt):
    pose = rig_pose(x, y, theta, pan, RigMount(height=0.3, forward_offset=0.05, camera_offset=0.02,
                                               tilt=tilt))
    np.testing.assert_allclose(pose.rotation.T @ pose.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(pose.rotation) == pytest.approx(1.0)
    assert abs(pose.rotation[2, 0]) < 1e-12        # no roll: rig x stays horizontal
    assert pose.is_valid()
    p = np.array([[x + 0.3, y - 0.2, 0.1], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(pose.to_world(pose.to_rig(p)), p, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(coords, coords, angles, st.floats(0.3, 1.5), angles)
def test_pan_towards_puts_target_on_the_optical_axis(x, y, theta, dist, bearing):
    mount = RigMount(height=0.3, forward_offset=0.07, camera_offset=0.03)
    axis = np.array([x, y]) + 0.07 * np.array([np.cos(theta), np.sin(theta)])
    target = np.r_[axis + dist * np.array([np.cos(bearing), np.sin(bearing)]), 0.3]
    pan = pan_towards(x, y, theta, target, mount)
    assert -np.pi <= pan < np.pi
    pose = RigPose.from_robot(x, y, theta, pan, mount)
    p = pose.to_rig(target)
    assert p[0] == pytest.approx(0.0, abs=1e-9) and p[1] == pytest.approx(0.0, abs=1e-9)
    assert p[2] == pytest.approx(dist - 0.03, abs=1e-9)
    # identical to planner_core's look-at rotation for a target at rig height
    np.testing.assert_allclose(pose.rotation, look_at_rotation(pose.translation, target), atol=1e-9)


def test_pan_towards_rejects_target_on_the_axis():
    with pytest.raises(HardwareConfigError):
        pan_towards(0.0, 0.0, 0.0, [0.0, 0.0, 1.0])
    with pytest.raises(HardwareConfigError):
        pan_towards(0.0, 0.0, 0.0, [np.nan, 0.0])


def test_camera_centres_and_projection_agree_with_eq19():
    pose = RigPose.from_robot(0.0, 0.0, 0.0, 0.0, RigMount(height=0.3))
    left, right = pose.camera_centres(0.12)
    np.testing.assert_allclose(left, [0.0, 0.06, 0.3])     # left camera on the robot's left
    np.testing.assert_allclose(right, [0.0, -0.06, 0.3])
    # a point 0.6 m ahead: xL = f (b/2) / Z > 0, xR = -f (b/2) / Z, y = 0
    cam = paper_camera()
    px = project(pose.to_rig([0.6, 0.0, 0.3]), cam.focal_px, cam.baseline)
    np.testing.assert_allclose(px, [cam.focal_px * 0.06 / 0.6, -cam.focal_px * 0.06 / 0.6, 0.0],
                               atol=1e-12)


def test_rig_pose_validation():
    with pytest.raises(HardwareConfigError, match="rig_pose.rotation"):
        RigPose(np.eye(2), np.zeros(3))
    with pytest.raises(HardwareConfigError, match="rig_pose.translation"):
        RigPose(np.eye(3), np.zeros(4))
    assert not RigPose(np.full((3, 3), np.nan), np.zeros(3)).is_valid()
    assert not RigPose(2.0 * np.eye(3), np.zeros(3)).is_valid()
    assert not RigPose(np.diag([1.0, 1.0, -1.0]), np.zeros(3)).is_valid()     # reflection
    assert not RigPose(np.eye(3), [0.0, np.inf, 0.0]).is_valid()
    pose = RigPose(np.eye(3), [1.0, 2.0, 3.0])
    assert not pose.rotation.flags.writeable
    assert pose.as_dict() == {"rotation": np.eye(3).tolist(), "translation": [1.0, 2.0, 3.0]}


def test_look_at_and_wrap_angle():
    pose = RigPose.look_at([0.0, 0.0, 0.3], [1.0, 1.0, 0.3])
    np.testing.assert_allclose(pose.to_rig([1.0, 1.0, 0.3]), [0.0, 0.0, np.sqrt(2.0)], atol=1e-12)
    np.testing.assert_allclose(wrap_angle([np.pi, -np.pi, 3 * np.pi / 2, 0.1]),
                               [-np.pi, -np.pi, -np.pi / 2, 0.1])


# --- TF frames (base_link -> pan_link -> optical frames) ------------------------------------
from dhc_hardware.vision.rig import optical_frame_transforms, pan_link_transform  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), theta=st.floats(-3.1, 3.1), pan=st.floats(-3.1, 3.1),
       height=st.floats(0.05, 1.0), forward=st.floats(-0.2, 0.2), offset=st.floats(-0.1, 0.1),
       tilt=st.floats(-0.6, 0.6), baseline=st.floats(0.05, 0.3))
def test_tf_chain_reproduces_the_rig_pose_and_camera_centres(x, y, theta, pan, height, forward, offset, tilt,
                                                            baseline):
    """world -> base_link -> pan_link -> optical frames gives RigPose.from_robot's rotation and
    camera centres: the TF tree is built from the same geometry as the planner's model."""
    mount = RigMount(height=height, forward_offset=forward, camera_offset=offset, tilt=tilt)
    c, s = np.cos(theta), np.sin(theta)
    r_wb, t_wb = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.array([x, y, 0.0])
    r_bp, t_bp = pan_link_transform(pan, mount)
    (r_pl, t_pl), (r_pr, t_pr) = optical_frame_transforms(mount, baseline)
    rig = RigPose.from_robot(x, y, theta, pan, mount)
    centres = rig.camera_centres(baseline)
    for (r, t), centre in (((r_pl, t_pl), centres[0]), ((r_pr, t_pr), centres[1])):
        r_w = r_wb @ r_bp @ r
        t_w = r_wb @ (r_bp @ t + t_bp) + t_wb
        np.testing.assert_allclose(r_w, rig.rotation, atol=1e-9)     # ideal pair: optical = rig axes
        np.testing.assert_allclose(t_w, centre, atol=1e-9)


def test_optical_frames_of_the_default_mount_in_numbers():
    (r_l, t_l), (r_r, t_r) = optical_frame_transforms(RigMount(), 0.12)
    np.testing.assert_allclose(t_l, [0.0, 0.06, 0.0], atol=1e-12)    # left camera: +y of the pan link
    np.testing.assert_allclose(t_r, [0.0, -0.06, 0.0], atol=1e-12)
    np.testing.assert_allclose(r_l, R_BODY_OPTICAL, atol=1e-12)      # z forward, x right, y down
    r, t = pan_link_transform(np.pi / 2, RigMount(height=0.3, forward_offset=0.05))
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(t, [0.05, 0.0, 0.3])


def test_rectification_rotates_each_optical_frame_back():
    """With rectification rotations, the right frame is at R_left^T (B, 0, 0) in the left one and
    rotated by R_left^T R_right (the calibration's x_R = R x_L + T with R = R2^T R1)."""
    from scipy.spatial.transform import Rotation
    r1 = Rotation.from_rotvec([0.01, -0.02, 0.015]).as_matrix()
    r2 = Rotation.from_rotvec([-0.012, 0.018, 0.01]).as_matrix()
    (r_l, t_l), (r_r, t_r) = optical_frame_transforms(RigMount(tilt=0.2), 0.1, r1, r2)
    np.testing.assert_allclose(r_l.T @ (t_r - t_l), r1.T @ [0.1, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(r_l.T @ r_r, r1.T @ r2, atol=1e-12)


@pytest.mark.parametrize("kwargs", [{"baseline": 0.0}, {"baseline": float("nan")},
                                    {"left_rectification": np.diag([1.0, 1.0, -1.0])},
                                    {"right_rectification": np.eye(2)}])
def test_optical_frames_reject_bad_geometry(kwargs):
    with pytest.raises(HardwareConfigError):
        optical_frame_transforms(RigMount(), **{"baseline": 0.12, **kwargs})
