"""dhc_hardware.vision.detection: per-colour ball detection with sub-pixel centroids.

Measured accuracy (54x43, f = 46.19 px, 300 random views at 0.25-0.8 m, default renderer):
the centroid error against the projected ball centre (inverse of eq. 19) is at most
0.14 px in xL/xR and 0.33 px in y, RMS 0.03 / 0.12 px, with a mean y bias of -0.10 px
from the overhead shading (the bias Appendix A corrects). Against the exact centre of
the sphere's elliptical image of an unshaded ball it is at most 0.05 px, RMS 0.013 px
(54x43, 150 views) and at most 0.04 px (1280x1024, 4 views). Asserted bounds: 0.2 / 0.4 px
(projection), 0.06 px (ellipse, 54x43), 0.1 px (ellipse, 1280x1024).
"""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from planner_core.stereo import project

from dhc_hardware.errors import HardwareConfigError, MeasurementRejected
from dhc_hardware.vision.colors import BallColor, ColorTable, default_color_table
from dhc_hardware.vision.detection import (BallDetector, DetectionResult, DetectorConfig, Reason,
                                           Rejection)
from dhc_hardware.vision.renderer import SyntheticStereoRenderer
from dhc_hardware.vision.rig import RigMount, RigPose, paper_camera

CAM = paper_camera()
TABLE = default_color_table()
POSE = RigPose.from_robot(0.0, 0.0, 0.0, 0.0, RigMount(height=0.3))


def _random_view(rng, cam, margin_px=1.5):
    """A random rig pose and a ball fully inside both images at depth 0.25-0.8 m."""
    while True:
        z = rng.uniform(0.25, 0.8)
        disp, rho = cam.focal_px * cam.baseline / z, cam.focal_px * 0.02 / z + margin_px
        lo, hi = -cam.cx + rho + disp / 2, cam.width - 1 - cam.cx - rho - disp / 2
        if lo < hi:
            break
    xm = rng.uniform(lo, hi)
    ym = rng.uniform(-cam.cy + rho, cam.height - 1 - cam.cy - rho)
    pose = RigPose.from_robot(*rng.uniform(-1, 1, 2), *rng.uniform(-np.pi, np.pi, 2))
    return pose, pose.to_world([xm * z / cam.focal_px, ym * z / cam.focal_px, z])


def _ellipse_centre(p_cam, f, radius=0.02):
    """Centre (x, y) of the image of a sphere (centre p_cam in a camera frame), px."""
    dist = np.linalg.norm(p_cam)
    sa, ct = radius / dist, p_cam[2] / dist
    rc = f * np.sqrt(1 - ct ** 2) * ct / (ct ** 2 - sa ** 2)
    return rc * p_cam[:2] / np.linalg.norm(p_cam[:2])


def _errors(cam, n, seed, ambient=0.55, supersample=8, against="projection", detector=None):
    rng = np.random.default_rng(seed)
    det = BallDetector(cam) if detector is None else detector
    errs, rejected = [], []
    for i in range(n):
        pose, point = _random_view(rng, cam, 1.5 if cam.width < 100 else 24)
        color = TABLE.colors[i % 8]
        r = SyntheticStereoRenderer(cam, [0], [color.bgr], [point], seed=i, ambient=ambient,
                                    supersample=supersample)
        res = det.detect(*r.render(pose))
        if not res.detections:
            rejected.append(res.rejections)
            continue
        p = pose.to_rig(point)
        if against == "projection":
            truth = project(p, cam.focal_px, cam.baseline)
        else:
            el = _ellipse_centre(p + [cam.baseline / 2, 0, 0], cam.focal_px)
            er = _ellipse_centre(p - [cam.baseline / 2, 0, 0], cam.focal_px)
            truth = np.array([el[0], er[0], 0.5 * (el[1] + er[1])])
        errs.append(res.detections[0].pixels - truth)
    return np.array(errs), rejected


def test_centroids_match_projected_centres_at_54x43():
    err, rejected = _errors(CAM, 300, seed=1)
    assert rejected == []                                         # every ball in view is found
    assert np.abs(err[:, :2]).max() <= 0.2
    assert np.abs(err[:, 2]).max() <= 0.4
    rms = np.sqrt((err ** 2).mean(axis=0))
    assert rms[0] <= 0.05 and rms[1] <= 0.05 and rms[2] <= 0.15
    # the raw centroids are biased (shading lifts the centroid, perspective widens the
    # disparity): this is what the bias correction of Appendix A removes
    assert -0.13 <= err[:, 2].mean() <= -0.07
    sem = err.std(axis=0, ddof=1) / np.sqrt(len(err))
    assert abs(err[:, 2].mean()) > 10 * sem[2]


def test_centroids_match_the_exact_sphere_image_centre_when_unshaded():
    err, _ = _errors(CAM, 150, seed=2, ambient=1.0, against="ellipse")
    assert np.abs(err).max() <= 0.06
    assert np.sqrt((err ** 2).mean()) <= 0.02


def test_full_resolution_1280x1024():
    cam = paper_camera(1)
    err, rejected = _errors(cam, 4, seed=3, ambient=1.0, supersample=1, against="ellipse")
    assert rejected == [] and len(err) == 4
    assert np.abs(err).max() <= 0.1


def _render(balls, pose=POSE, cam=CAM, **kw):
    """balls: [(colour name, world position)]."""
    return SyntheticStereoRenderer(cam, range(len(balls)), [TABLE[c].bgr for c, _ in balls],
                                   [p for _, p in balls], **kw).render(pose)


def _reasons(result):
    return {r.color: (str(r.reason), r.side) for r in result.rejections}


def test_every_colour_is_either_detected_or_rejected():
    res = BallDetector(CAM).detect(*_render([("red", [0.5, 0.05, 0.3]), ("blue", [0.6, -0.1, 0.32])]))
    assert isinstance(res, DetectionResult)
    assert sorted(res.by_color()) == ["blue", "red"]
    assert _reasons(res) == {c: ("missing", "both") for c in TABLE.names if c not in ("red", "blue")}
    red = res.by_color()["red"]
    assert red.pixels[0] - red.pixels[1] == pytest.approx(CAM.focal_px * 0.12 / 0.5, abs=0.1)
    assert red.pixels[2] == pytest.approx(0.5 * (red.left[1] + red.right[1]))
    assert red.area_left >= 10 and red.area_right >= 10


def test_ambiguous_when_two_blobs_share_a_colour():
    res = BallDetector(CAM).detect(*_render([("green", [0.5, 0.1, 0.3]), ("green", [0.5, -0.1, 0.3])]))
    assert res.detections == ()
    assert _reasons(res)["green"] == ("ambiguous", "both")


def test_missing_in_one_image():
    # 0.3 m ahead, 10 cm left: in the left image only (right image: xR < -cx)
    res = BallDetector(CAM).detect(*_render([("yellow", [0.3, 0.15, 0.3])]))
    assert _reasons(res)["yellow"] in (("missing", "right"), ("border", "right"))
    res = BallDetector(CAM).detect(*_render([("yellow", [0.3, 0.2, 0.3])]))
    assert _reasons(res)["yellow"] == ("missing", "right")


def test_ball_cut_by_the_border_is_rejected():
    z = 0.5
    x = -CAM.cx * z / CAM.focal_px                     # on the left edge of the mid image
    res = BallDetector(CAM).detect(*_render([("cyan", [z, -x + 0.06, 0.3])]))
    assert _reasons(res)["cyan"][0] == "border"


def test_too_small():
    res = BallDetector(CAM, config=DetectorConfig(min_area_px=40)).detect(
        *_render([("purple", [0.5, 0.0, 0.3])]))
    assert _reasons(res)["purple"] == ("too_small", "both")


def test_touching_balls_are_rejected_as_occluded():
    res = BallDetector(CAM).detect(*_render([("red", [0.5, 0.0, 0.3]), ("blue", [0.6, -0.035, 0.3])]))
    assert _reasons(res)["red"][0] == "occluded" and _reasons(res)["blue"][0] == "occluded"


def test_faint_foreign_colour_next_to_the_ball_is_rejected():
    left, right = _render([("red", [0.5, 0.0, 0.3])], noise_sigma=0.0)
    det = BallDetector(CAM)
    for img in (left, right):
        mask = img[..., 2] > 150                                 # the red core
        rows, cols = np.nonzero(mask)
        r, c = int(np.median(rows)), cols.max() + 2              # 2 px right of the core
        img[r, c] = (0.85 * img[r, c] + 0.15 * np.array(TABLE["blue"].bgr)).astype(np.uint8)
    res = det.detect(left, right)
    assert _reasons(res)["red"][0] == "occluded"
    assert "foreign" in [r for r in res.rejections if r.color == "red"][0].message
    relaxed = BallDetector(CAM, config=DetectorConfig(max_foreign_dn=None))
    assert "red" in relaxed.detect(left, right).by_color()


@pytest.mark.parametrize("gap_px,occluded", [(1, True), (2, True), (3, False), (4, False)])
def test_another_colour_occludes_only_where_its_edge_meets_the_balls_edge(gap_px, occluded):
    """A 2-px blob of another colour (a far ball) ``gap_px`` columns beyond the ball's
    thresholded pixels: within 2 px its blended edge meets the 1-px edge the centroid uses
    (occluded); from 3 px on it is left out of the ring and the foreign-colour check, and
    the centroid is the one without it."""
    left, right = _render([("red", [0.5, 0.0, 0.3])], noise_sigma=0.0)
    det = BallDetector(CAM)
    clean = det.detect(left, right).by_color()["red"]
    for img in (left, right):
        own = det._labels(img) == TABLE.names.index("red") + 1
        rows, cols = np.nonzero(own)
        r, c = int(np.median(rows)), int(cols[rows == int(np.median(rows))].max()) + gap_px
        img[r:r + 2, c] = TABLE["yellow"].bgr
    res = det.detect(left, right)
    if occluded:
        assert _reasons(res)["red"][0] == "occluded", res
    else:
        got = res.by_color()["red"]
        np.testing.assert_allclose(got.pixels, clean.pixels, atol=1e-9)


def test_epipolar_and_disparity_checks():
    left, right = _render([("orange", [0.5, 0.0, 0.3])], noise_sigma=0.0)
    det = BallDetector(CAM)
    res = det.detect(left, np.roll(right, 3, axis=0))           # right image 3 rows lower
    assert _reasons(res)["orange"] == ("epipolar", "pair")
    res = det.detect(right, left)                               # swapped: negative disparity
    assert _reasons(res)["orange"] == ("disparity", "pair")
    assert "disparity" in str(Rejection("orange", Reason.DISPARITY, "pair", "d < 0").to_error())


def test_low_contrast():
    table = ColorTable([BallColor("pale", ((0, 10), (170, 179)), saturation=(20, 255), value=(50, 255))])
    img = np.full((43, 54, 3), 100, np.uint8)
    img[20:23, 25:28] = (95, 95, 110)                           # |c - bg| = 12 DN < 20 DN
    res = BallDetector(CAM, table).detect(img, img)
    assert _reasons(res)["pale"] == ("low_contrast", "both")


@pytest.mark.parametrize("image", [np.zeros((43, 54), np.uint8), np.zeros((43, 54, 3), np.float32),
                                   np.zeros((42, 54, 3), np.uint8), "not an image", None])
def test_bad_images_raise_measurement_rejected(image):
    good = np.zeros((43, 54, 3), np.uint8)
    with pytest.raises(MeasurementRejected) as err:
        BallDetector(CAM).detect(good, image)
    assert err.value.reason == "bad_image"


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(0.0, 1.0))
def test_garbage_images_never_crash(seed, density):
    rng = np.random.default_rng(seed)
    img = np.where(rng.random((43, 54, 1)) < density, rng.integers(0, 256, (43, 54, 3)), 100)
    res = BallDetector(CAM).detect(img.astype(np.uint8), rng.integers(0, 256, (43, 54, 3), np.uint8))
    names = [d.color for d in res.detections] + [r.color for r in res.rejections]
    assert sorted(names) == sorted(TABLE.names)
    for d in res.detections:
        assert np.all(np.isfinite(d.pixels)) and d.pixels[0] - d.pixels[1] >= CAM.min_disparity_px


@pytest.mark.parametrize("kwargs,field", [({"min_area_px": 0}, "min_area_px"),
                                          ({"max_dy_px": 0.0}, "max_dy_px"),
                                          ({"border_margin_px": -1}, "border_margin_px"),
                                          ({"ring_px": 0}, "ring_px"),
                                          ({"min_contrast": np.nan}, "min_contrast"),
                                          ({"max_foreign_dn": 0.0}, "max_foreign_dn"),
                                          ({"coarse_factor": 1.5}, "coarse_factor")])
def test_config_validation(kwargs, field):
    with pytest.raises(HardwareConfigError, match=field):
        DetectorConfig(**kwargs)


def test_config_scales_with_the_image_width():
    assert DetectorConfig.for_width(54) == DetectorConfig()
    full = DetectorConfig.for_width(1296)                       # 24 x 54
    assert (full.min_area_px, full.max_dy_px, full.ring_px) == (1152, 24.0, 10)
    assert DetectorConfig.for_width(1296, ring_px=3).ring_px == 3
