"""planner_core.stereo_sim (measurement models) and planner_core.table_one (Table I rules)."""
import numpy as np
import pytest

from planner_core.errors import PlannerConfigError
from planner_core.stereo import P_R1, StereoCamera, measurement_covariance
from planner_core.stereo_sim import filter_errors, simulate

CAM = StereoCamera.from_fov(1024, 1024, 70.0)
POS = np.array([40.0, 0.0, 0.0])
AIM = np.zeros(3)


def test_rounded_measurements_are_deterministic_and_on_the_pixel_grid():
    truth = np.random.default_rng(1).standard_normal((50, 3))
    z1, ok1 = simulate(CAM, P_R1, POS, AIM, truth, np.random.default_rng(2), "rounded")
    z2, ok2 = simulate(CAM, P_R1, POS, AIM, truth, np.random.default_rng(3), "rounded")
    assert ok1.all() and np.array_equal(z1, z2)         # no noise: the same from one pose
    # the triangulated point re-projects onto integer pixel centres
    from planner_core.stereo import look_at_rotation, project
    rot = look_at_rotation(POS, AIM)
    pix = project((z1 - POS) @ rot, CAM.focal_px, CAM.baseline)
    img = pix + np.array([CAM.cx, CAM.cx, CAM.cy])
    np.testing.assert_allclose(img, np.round(img), atol=1e-6)
    # the rounding error in depth at 40 baselines is of the order of a baseline
    assert np.max(np.abs(z1 - truth)) > 0.3


def test_gaussian_and_pixel_models_match_q():
    truth = np.zeros((20000, 3))
    q, _ = measurement_covariance(CAM, POS, AIM, P_R1)
    for noise, rtol in (("gaussian", 0.05), ("pixel", 0.1)):
        z, ok = simulate(CAM, P_R1, POS, AIM, truth, np.random.default_rng(0), noise)
        assert ok.all()
        np.testing.assert_allclose(np.cov(z.T), q, rtol=rtol, atol=0.02 * q.max())
    zq, _ = simulate(CAM, P_R1, POS, AIM, truth, np.random.default_rng(0), "quantized")
    # the grid adds variance (and the pixel noise dithers it, so it is not deterministic)
    assert np.var(zq[:, 0]) > np.var(z[:, 0]) and np.unique(zq[:, 0]).size > 1


def test_filter_errors_repeat_views_under_rounding_gain_almost_nothing():
    cams = np.repeat(POS[None], 6, axis=0)
    lms = np.zeros(6, dtype=np.intp)
    args = (CAM, P_R1, AIM[None], np.eye(3)[None], cams, lms)
    white = filter_errors(*args, runs=400, seed=0, noise="gaussian")
    rounded = filter_errors(*args, runs=400, seed=0, noise="rounded")
    gain_w = white[:, 1].mean() - white[:, -1].mean()
    gain_r = rounded[:, 1].mean() - rounded[:, -1].mean()
    # repeating a biased measurement pulls the estimate further onto it: no gain, or a loss
    assert gain_w > 0.2 and gain_r < 0.25 * gain_w
    with pytest.raises(PlannerConfigError, match="noise"):
        filter_errors(*args, runs=2, noise="bad")
    with pytest.raises(PlannerConfigError, match="runs"):
        filter_errors(*args, runs=0)
    with pytest.raises(PlannerConfigError, match="quantum_px"):
        simulate(CAM, P_R1, POS, AIM, np.zeros((1, 3)), np.random.default_rng(), "rounded", 0.0)


@pytest.fixture(scope="module")
def vi_a():
    from planner_core.local_dp import solve_local
    from planner_core.presets import local_problem
    prob = local_problem("paper-vi-a")
    return prob, solve_local(prob)


def test_policy_paths_share_start_and_horizon(vi_a):
    from planner_core.table_one import policy_paths
    prob, sol = vi_a
    paths = policy_paths(sol, 12, n_seeds=3)
    starts = {int(p[0]) for ps in paths.values() for p in ps}
    assert len(starts) == 1 and all(len(p) == 13 for ps in paths.values() for p in ps)
    assert len(paths["random"]) == 3 and np.all(paths["static"][0] == paths["static"][0][0])
    ro = sol.rollout(int(paths["optimal"][0][0]))
    np.testing.assert_array_equal(paths["optimal"][0][:ro.poses.size], ro.poses)
    assert np.all(paths["optimal"][0][ro.poses.size:] == ro.poses[-1])   # then it stays


def test_exact_rule_is_eq3_on_the_kf_and_rounded_static_only_gains_once(vi_a):
    from planner_core.kalman import covariance_update
    from planner_core.table_one import exact_rewards, score_policies
    prob, sol = vi_a
    w = int(sol.pose_space.boundary[0])
    g = exact_rewards(sol, np.array([w, w, w]), prob.prior_cov)
    s1 = covariance_update(prob.prior_cov, sol.q[w])
    s2 = covariance_update(s1, sol.q[w])
    np.testing.assert_allclose(g, [np.sqrt(np.trace(prob.prior_cov - s1)),
                                   np.sqrt(np.trace(s1 - s2))])
    ex = score_policies(prob, sol, "exact", horizon=8)
    ro = score_policies(prob, sol, "empirical", "rounded", horizon=8, runs=100)
    # a static rig repeats its rounding: a repeated view removes almost nothing
    assert ro["static"].reward < 0.8 * ex["static"].reward
    for name, s in ro.items():
        assert s.reward == pytest.approx(s.info - s.travel)
    with pytest.raises(PlannerConfigError, match="rule"):
        score_policies(prob, sol, "oracle")
