"""dhc_replay.estimator_setup: node parameter defaults, params files, priors, estimator set-up."""
import types

import numpy as np
import pytest
import yaml

from dhc_hardware.errors import HardwareConfigError
from dhc_replay.estimator_setup import (LandmarkPriors, build_estimator, load_params_file, node_parameter_defaults,
                                        priors_from_bundle, priors_from_estimates, resolve_params, run_params_file)


def test_defaults_are_the_nodes_parameter_table():
    from dhc_triangulation.triangulation_kf_node import PARAMETERS
    assert node_parameter_defaults() == {k: v[0] for k, v in PARAMETERS.items()}


def test_the_nodes_mocap_frames_are_the_shared_default():
    """The table holds a literal (read from the source), equal to the shared default."""
    from dhc_ros_util import DEFAULT_MOCAP_FRAME_IDS
    assert node_parameter_defaults()["mocap_frame_ids"] == list(DEFAULT_MOCAP_FRAME_IDS)


def test_defaults_of_a_module_without_a_table(tmp_path, monkeypatch):
    (tmp_path / "no_table_mod.py").write_text("PARAMETERS = dict(a=1)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(HardwareConfigError, match="no literal PARAMETERS"):
        node_parameter_defaults("no_table_mod")
    with pytest.raises(HardwareConfigError, match="not installed"):
        node_parameter_defaults("surely_not_a_module_xyz")


def test_params_file_formats(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump({"/r1/triangulation_kf": {"ros__parameters": {"max_range_m": 0.7}}}))
    assert load_params_file(p) == {"max_range_m": 0.7}
    p.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"downsample": 12}}}))
    assert load_params_file(p) == {"downsample": 12}
    p.write_text(yaml.safe_dump({"navigator": {"a": 1}, "triangulation_kf": {"downsample": 8}}))
    assert load_params_file(p) == {"downsample": 8}
    for bad in ("[1, 2]", "navigator: {a: 1}", "{unclosed"):
        p.write_text(bad)
        with pytest.raises(HardwareConfigError, match="params file"):
            load_params_file(p)
    with pytest.raises(HardwareConfigError):
        load_params_file(tmp_path / "missing.yaml")


def test_run_params_file_and_precedence(tmp_path):
    run = tmp_path / "run"
    (run / "params").mkdir(parents=True)
    (run / "bag").mkdir()
    assert run_params_file(run / "bag", "r1") is None
    pfile = run / "params" / "r1__triangulation_kf.yaml"
    pfile.write_text(yaml.safe_dump({"/r1/triangulation_kf": {"ros__parameters": {
        "robot_id": "r1", "max_range_m": 0.7, "downsample": 12}}}))
    assert run_params_file(run / "bag", "r1") == pfile.resolve()
    assert run_params_file(run / "bag" / "bag.mcap", "r1") == pfile.resolve()
    params, source = resolve_params(run / "bag", "r1", overrides={"downsample": 6})
    assert params["max_range_m"] == 0.7 and params["downsample"] == 6 and params["robot_id"] == "r1"
    assert source == f"{pfile.resolve()} + command-line overrides"
    assert params["min_disparity_px"] == node_parameter_defaults()["min_disparity_px"]
    params, source = resolve_params(tmp_path / "elsewhere", "r3")
    assert source == "node defaults" and params["robot_id"] == "r3"       # the robot's own name
    with pytest.raises(HardwareConfigError, match="not a triangulation_kf parameter"):
        resolve_params(run / "bag", "r1", overrides={"nope": 1})


def _est_msg(n_obs):
    t = types.SimpleNamespace
    return t(estimates=[t(landmark_id=i, color=c, position=t(x=float(i), y=0.5, z=0.2),
                          covariance=np.eye(3).ravel() * 0.01 * (i + 1), n_observations=n)
                        for i, c, n in ((2, "blue", n_obs), (1, "red", 0))])


def test_priors_from_a_prior_only_estimates_message():
    pri = priors_from_estimates(_est_msg(0))
    assert pri.ids == (1, 2) and pri.colors == ("red", "blue")
    assert pri.means.tolist() == [[1.0, 0.5, 0.2], [2.0, 0.5, 0.2]]
    assert pri.covariances[1].tolist() == (np.eye(3) * 0.03).tolist()
    assert priors_from_estimates(_est_msg(3)) is None                  # already fused: not priors
    assert priors_from_estimates(types.SimpleNamespace(estimates=[])) is None


def test_priors_validation():
    with pytest.raises(HardwareConfigError, match="no landmarks"):
        LandmarkPriors((), (), np.zeros((0, 3)), np.zeros((0, 3, 3)), "x")
    with pytest.raises(HardwareConfigError, match="expected 1"):
        LandmarkPriors((1,), ("red",), np.zeros((2, 3)), np.zeros((1, 3, 3)), "x")
    with pytest.raises(HardwareConfigError, match="not finite"):
        LandmarkPriors((1,), ("red",), np.full((1, 3), np.nan), np.zeros((1, 3, 3)), "x")


def test_priors_from_a_bundle(tmp_path):
    from planner_core.errors import BundleError
    with pytest.raises(BundleError):
        priors_from_bundle(tmp_path / "no_bundle")


def test_build_estimator_mirrors_the_node_parameters():
    params = node_parameter_defaults()
    params.update(robot_id="r2", max_range_m=0.8, innovation_gate_probability=0.99, pixel_sigma_floor_px=0.2)
    pri = priors_from_estimates(_est_msg(0))
    setup = build_estimator(params, pri)
    est = setup.estimator
    assert est.robot_id == "r2" and est.max_range_m == 0.8 and sorted(est.filters) == [1, 2]
    assert est.rig_position_sigma_m == params["rig_position_sigma_m"]
    assert (setup.camera.width, setup.camera.height) == (54, 43) and not setup.needs_rectify
    from planner_core.stereo import P_R1
    assert np.allclose(est.pipeline.bias_model.pixel_cov, P_R1 + 0.04 * np.eye(3))
    assert est.pipeline.landmark_ids == {"red": 1, "blue": 2}
    obs_only = build_estimator(params, pri, with_pipeline=False)
    assert obs_only.estimator.pipeline is None and obs_only.camera is None
    with pytest.raises(HardwareConfigError, match="pixel_covariance"):
        build_estimator(dict(params, pixel_covariance="P_r9"), pri)
