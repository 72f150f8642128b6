"""dhc_triangulation.estimator: render -> detect -> triangulate -> KF, and the rejection paths."""
import math

import numpy as np
import pytest

from dhc_hardware.vision.bias import BiasModel
from dhc_hardware.vision.colors import default_color_table
from dhc_hardware.vision.measurement import MeasurementPipeline
from dhc_hardware.vision.renderer import SyntheticStereoRenderer
from dhc_hardware.vision.rig import RigMount, paper_camera
from dhc_triangulation.estimator import Fused, LandmarkEstimator
from planner_core.stereo import P_R1

TABLE = default_color_table()
COLORS = ["red", "blue"]
TRUTH = np.array([[0.45, 0.02, 0.20], [0.40, -0.35, 0.20]])


def make(gate=0.9999, prior_sigma=0.05):
    cam = paper_camera()
    pipeline = MeasurementPipeline(cam, bias_model=BiasModel.identity(P_R1),
                                   landmark_ids={"red": 10, "blue": 11}, extrapolation_margin=None)
    prior = TRUTH + np.array([[0.02, -0.01, 0.0], [-0.015, 0.02, 0.0]])
    est = LandmarkEstimator([10, 11], prior, [prior_sigma ** 2 * np.eye(3)] * 2, COLORS, pipeline,
                            RigMount(height=0.30), robot_id="r1", max_range_m=1.0,
                            gate_probability=gate, rig_position_sigma_m=0.002, rig_yaw_sigma_rad=0.003)
    renderer = SyntheticStereoRenderer(cam, [10, 11], [TABLE[c].bgr for c in COLORS], TRUTH, seed=1)
    return est, renderer


def look(est, target):
    x, y, yaw = 0.0, 0.0, 0.0
    pan = math.atan2(target[1] - y, target[0] - x) - yaw
    return (x, y, yaw), pan


def test_rendered_pair_is_fused_close_to_the_truth():
    est, renderer = make()
    pose, pan = look(est, TRUTH[0])
    left, right = renderer.render(est.rig_pose(pose, pan))
    res = est.process_pair(left, right, pose, pan, 123)
    ids = [f.landmark_id for f in res.fused]
    assert 10 in ids
    f = next(f for f in res.fused if f.landmark_id == 10)
    assert np.linalg.norm(f.point - TRUTH[0]) < 0.02          # 54x43 px at 0.45 m
    assert est.filters[10].n_updates == 1 and est.observers[10] == ["r1"]
    # Q includes the rig-pose term: at least the position variance in x and y
    assert f.covariance[0, 0] >= 0.002 ** 2 and f.covariance[1, 1] >= 0.002 ** 2
    assert f.stamp_ns == 123


def test_filter_error_shrinks_with_observations_and_stays_consistent():
    est, renderer = make()
    errs = []
    for k in range(6):
        pose = (0.0, -0.1 + 0.04 * k, 0.0)
        pan = math.atan2(TRUTH[0][1] - pose[1], TRUTH[0][0] - pose[0])
        left, right = renderer.render(est.rig_pose(pose, pan))
        est.process_pair(left, right, pose, pan, k)
        errs.append(np.linalg.norm(est.filters[10].mean - TRUTH[0]))
    assert est.filters[10].n_updates >= 5
    assert errs[-1] < 0.005
    assert est.filters[10].nees(TRUTH[0]) < 16.27               # chi2(3) 99.9 %


def _fused(point, cov, lid=10):
    z = np.zeros(3)
    return Fused(lid, "red", np.asarray(point, float), np.asarray(cov, float), z, z, np.eye(3), z, 0)


def test_nan_observation_is_rejected_and_filter_unchanged():
    est, _ = make()
    before = est.filters[10].mean.copy()
    res = est.process_observation(_fused([np.nan, 0.0, 0.2], 1e-4 * np.eye(3)))
    assert res.fused == () and res.rejected[0].reason == "non_finite"
    np.testing.assert_array_equal(est.filters[10].mean, before)
    assert est.rejections["non_finite"] == 1


def test_outlier_fails_the_innovation_gate():
    est, _ = make()
    res = est.process_observation(_fused(TRUTH[0] + [1.0, 0.0, 0.0], 1e-4 * np.eye(3)))
    assert res.rejected[0].reason == "innovation_gate"
    assert est.filters[10].n_updates == 0


def test_unknown_landmark_and_bad_covariance_rejected():
    est, _ = make()
    assert est.process_observation(_fused(TRUTH[0], 1e-4 * np.eye(3), lid=99)).rejected[0].reason == "unknown_landmark"
    res = est.process_observation(_fused(TRUTH[0], -np.eye(3)))
    assert res.rejected and res.rejected[0].reason in ("filter", "covariance", "innovation_gate")
    assert est.filters[10].n_updates == 0


def test_far_ball_is_rejected_by_range():
    est, renderer = make()
    est.max_range_m = 0.3
    pose, pan = look(est, TRUTH[0])
    left, right = renderer.render(est.rig_pose(pose, pan))
    res = est.process_pair(left, right, pose, pan, 0)
    assert any(r.reason == "max_range" for r in res.rejected)
    assert res.fused == ()


# --- rig stillness: a pair imaged while the rig moved is rejected -----------------------------

def _histories(pan_values, pose_values=None, step_ns=50_000_000):
    from dhc_triangulation.estimator import StampedHistory
    poses, pans = StampedHistory(), StampedHistory()
    for k, v in enumerate(pan_values):
        pans.add(k * step_ns, v)
    for k, v in enumerate(pose_values or [(0.0, 0.0, 0.0)] * len(pan_values)):
        poses.add(k * step_ns, v)
    return poses, pans


def test_history_between_includes_the_sample_in_effect_at_the_start():
    from dhc_triangulation.estimator import StampedHistory
    h = StampedHistory()
    for t, v in ((30, "c"), (0, "a"), (10, "b"), (50, "d")):      # arrival order != stamp order
        h.add(t, v)
    assert h.between(15, 40) == ["b", "c"]
    assert h.between(10, 10) == ["b"]
    assert h.between(-5, 5) == ["a"]
    assert h.between(60, 70) == ["d"]
    assert StampedHistory().between(0, 10) == []


def test_history_spanning_adds_the_next_reading_only_when_none_fell_in_the_window():
    from dhc_triangulation.estimator import StampedHistory
    h = StampedHistory()
    for t, v in ((30, "c"), (0, "a"), (10, "b"), (50, "d"), (70, "e")):
        h.add(t, v)
    assert h.spanning(15, 40) == ["b", "c"]              # read during the window: nothing after
    assert h.spanning(31, 45) == ["c", "d"]              # not read during it: the next reading
    assert h.spanning(10, 10) == ["b", "c"]
    assert h.spanning(60, 70) == ["d", "e"]              # a reading at the end is inside
    assert h.spanning(80, 90) == ["e"]
    assert StampedHistory().spanning(0, 10) == []


def test_motion_limits_reject_a_pan_not_read_during_the_window():
    """The 3-robot mission case (servo driver stalled under load): the last pan reading is
    0.83 s before the image (1.583 rad), the next 0.16 s after it (1.786 rad). Nothing was
    read in the window, so the pair was taken as still and triangulated with a pan 11.6 deg
    off: cyan 9.8 cm wrong, NEES 1211. The bracketing readings show the swing."""
    from dhc_triangulation.estimator import MotionLimits, StampedHistory
    stamp = 10_000_000_000
    poses, pans = StampedHistory(), StampedHistory()
    for dt in range(-1000, 300, 20):                 # mocap at 50 Hz, the robot standing
        poses.add(stamp + dt * 1_000_000, (-0.401, 0.499, -0.015))
    pans.add(stamp - 830_000_000, 1.583)
    pans.add(stamp + 159_000_000, 1.786)
    r = MotionLimits().check(poses, pans, stamp)
    assert r is not None and r.reason == "rig_moving" and "pan moved 11.63 deg" in r.detail
    # a still servo read as rarely is still
    still = StampedHistory()
    still.add(stamp - 830_000_000, 1.786)
    still.add(stamp + 159_000_000, 1.7861)
    assert MotionLimits().check(poses, still, stamp) is None


def test_motion_limits_reject_a_servo_still_swinging():
    from dhc_triangulation.estimator import MotionLimits
    # the mission case: joint readings 0.21 -> 0.36 rad 50 ms apart, image right after arrival
    poses, pans = _histories([0.0, 0.06, 0.21, 0.3636, 0.3636])
    r = MotionLimits().check(poses, pans, 4 * 50_000_000 + 5_000_000)
    assert r is not None and r.reason == "rig_moving" and "pan moved 17.39 deg" in r.detail   # 0.06 (in effect at -150 ms) .. 0.3636
    # 0.2 s later the window holds the settled servo only
    poses, pans = _histories([0.0, 0.06, 0.21, 0.3636, 0.3636, 0.3636, 0.3636, 0.3636])
    assert MotionLimits().check(poses, pans, 7 * 50_000_000 + 5_000_000) is None
    # window 0 disables the check
    poses, pans = _histories([0.0, 0.3])
    assert MotionLimits(window_s=0.0).check(poses, pans, 50_000_001) is None


def test_motion_limits_base_translation_and_rotation():
    from dhc_triangulation.estimator import MotionLimits
    jitter = [(0.001 * (-1) ** k, 0.0, 0.002 * (-1) ** k) for k in range(6)]     # mocap noise only
    poses, pans = _histories([0.1] * 6, jitter)
    assert MotionLimits().check(poses, pans, 5 * 50_000_000) is None
    driving = [(0.02 * k, 0.0, 0.0) for k in range(6)]                           # 0.4 m/s
    poses, pans = _histories([0.1] * 6, driving)
    r = MotionLimits().check(poses, pans, 5 * 50_000_000)
    assert r.reason == "rig_moving" and "base moved 60.0 mm" in r.detail
    turning = [(0.0, 0.0, math.pi - 0.01 + 0.01 * k) for k in range(6)]          # across +-pi
    poses, pans = _histories([0.1] * 6, [(x, y, math.atan2(math.sin(a), math.cos(a))) for x, y, a in turning])
    r = MotionLimits().check(poses, pans, 5 * 50_000_000)
    assert r.reason == "rig_moving" and "base turned 1.72 deg" in r.detail


@pytest.mark.parametrize("key,value", [("rig_still_window_s", -1.0), ("rig_still_max_pan_rad", float("nan"))])
def test_motion_limits_bad_parameters(key, value):
    from dhc_hardware.errors import HardwareConfigError
    from dhc_triangulation.estimator import MotionLimits
    with pytest.raises(HardwareConfigError, match=key):
        MotionLimits.from_params({key: value})
    assert MotionLimits.from_params({}) == MotionLimits()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ball_at_the_image_border_gives_a_sighting_that_re_aims_the_rig(sign):
    """Pointed off by 0.2-0.6 rad, red is cut by the border of one image (or out of the
    other): it is not measured, but its sighting bears within 0.05 rad of the truth, and
    re-pointing at the sighting gives a fused measurement."""
    est, renderer = make()
    pose, pan0 = look(est, TRUTH[0])
    rig_xy = np.asarray(pose[:2])
    seen = []
    for off in np.linspace(0.2, 0.6, 9):
        pan = pan0 + sign * off
        left, right = renderer.render(est.rig_pose(pose, pan))
        res = est.process_pair(left, right, pose, pan, 7)
        if 10 in [f.landmark_id for f in res.fused]:
            continue
        for s in res.sightings:
            if s.landmark_id == 10:
                seen.append((off, s))
    assert len(seen) >= 2, seen
    assert {s.reason for _, s in seen} & {"border", "missing"}
    truth_bearing = math.atan2(*(TRUTH[0][:2] - rig_xy)[::-1])
    for off, s in seen:
        assert s.color == "red" and s.stamp_ns == 7
        bearing = math.atan2(*(s.point[:2] - rig_xy)[::-1])
        assert abs(bearing - truth_bearing) < 0.05, (off, s)
        aim = math.atan2(s.point[1] - pose[1], s.point[0] - pose[0])
        left, right = renderer.render(est.rig_pose(pose, aim))
        before = est.filters[10].n_updates
        res = est.process_pair(left, right, pose, aim, 8)
        assert 10 in [f.landmark_id for f in res.fused], (off, res.rejected)
        assert est.filters[10].n_updates == before + 1


def test_no_sighting_of_a_ball_seen_nowhere():
    est, renderer = make()
    pose, pan0 = look(est, TRUTH[0])
    pan = pan0 + math.pi               # looking away from both balls
    left, right = renderer.render(est.rig_pose(pose, pan))
    res = est.process_pair(left, right, pose, pan, 1)
    assert res.fused == () and res.sightings == ()
