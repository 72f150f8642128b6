"""planner_core.rvi_compare / rvi_plots / dhc-plan compare-rvi on a small, fast §VI-B instance."""
import io
import json
import contextlib

import numpy as np
import pytest
import yaml

from planner_core import cli, rvi_compare as rc
from planner_core.commands.compare_rvi import format_table, parse_horizons
from planner_core.errors import PlannerConfigError
from planner_core.scenario import load_scenario


def small_doc():
    """Three statues 70 m apart, 40 views on three shells, a coarse C: a §VI-B in miniature."""
    return {
        "format": 1, "name": "mini-queens", "units": "m",
        "templates": {"shells": {"kind": "hemispherical_shells", "n_views": 40,
                                 "radii": [20.0, 30.0, 40.0], "seed": 0}},
        "landmarks": [{"id": i, "mean": [70.0 * i, 10.0 * (i % 2), 2.5], "covariance": 1.0}
                      for i in range(3)],
        "sensor": {"camera": {"width": 1024, "height": 1024, "fov_deg": 70, "baseline": 1.0,
                              "min_disparity_px": 0.5}, "pixel_cov": "P_r1"},
        "covariance": {"n_l": 6, "n_a": 3, "n_t": 20, "kappa_l": 9, "kappa_a": 3,
                       "lambda_max": 1.0, "seed": 0},
        "dp": {"rho": 0.001, "gamma": 0.999, "tolerance": 1e-9},
        "team": {"robots": [{"id": "r1", "start": [-60.0, 0.0, 0.0]}]},
        "outlines": [{"name": "pool", "closed": True,
                      "points": [[60.0, -30.0], [80.0, -30.0], [80.0, -50.0], [60.0, -50.0]]}],
    }


@pytest.fixture(scope="module")
def comp():
    return rc.compare_rvi(small_doc(), horizons=[1, 3], runs=40, seed=3)


def test_numbers_are_finite_and_consistent(comp):
    d = rc.comparison_dict(comp)
    json.dumps(d)                                     # plain JSON
    rows = [d["cluster_dp"]] + d["rvi"]
    for r in rows:
        for key in ("planning_seconds", "mean_plan_seconds", "peak_memory_MB", "length",
                    "final_error_mean", "final_error_std"):
            assert np.isfinite(r[key]) and r[key] >= 0, key
        assert r["planning_seconds"] > 0 and r["peak_memory_MB"] > 0 and r["nodes"] > 0
        assert r["observations"] >= 3 and len(r["error_mean"]) == r["observations"] + 1
    assert [r["horizon"] for r in d["rvi"]] == [1, 3]
    assert d["time_ratio_rvi_over_cluster_at_max_horizon"] == pytest.approx(
        d["rvi"][-1]["planning_seconds"] / d["cluster_dp"]["planning_seconds"])
    # the cluster DP's time includes its local DP
    assert d["cluster_dp"]["planning_seconds"] >= d["cluster_dp"]["local_dp_seconds"]
    assert d["cluster_dp"]["local_solves"] == 1       # identical shells: one solve, translated
    # both start from the same pose: the entry point nearest to the robot start (-60, 0, 0)
    start = np.array(d["start_position"])
    for run in (comp.cluster,) + comp.rvi:
        np.testing.assert_allclose(run.waypoints[0], start)
    # the paper regime: finite delta, the DP's travel trade-off, sqrt(trace) cost
    p = d["params"]
    assert p["regime"] == "paper" and p["epsilon"] == 1e-4 and p["cost"] == "rms"
    assert p["travel_weight"] == pytest.approx(0.001 / 0.999) and p["candidates"] == "selected"
    assert 0.0 < p["delta"] < 50.0
    rvi1 = comp.rvi[0]
    assert rvi1.n_plans >= 3                          # at least one plan per landmark
    assert all(s > 0 for s in rvi1.plan_seconds)


def test_both_methods_reach_the_threshold(comp):
    # RVI: exact KF covariance below the threshold for every landmark (its stopping rule)
    for run in comp.rvi:
        assert run.finished.all()
        assert np.all(run.final_lambda_max < comp.setup.threshold)
    # cluster DP: its own (projected) model reaches the zero state for every landmark;
    # the exact covariance is reported as it is
    assert comp.cluster.finished_planner.all()
    assert np.all(np.isfinite(comp.cluster.final_lambda_max))
    assert np.all(comp.cluster.final_lambda_max < 1.0)            # far below the prior
    # every landmark is observed by both
    for run in (comp.cluster,) + comp.rvi:
        assert set(run.targets[run.observe].tolist()) == {0, 1, 2}


def test_monte_carlo_error_decreases_with_observations(comp):
    for run in (comp.cluster,) + comp.rvi:
        mean, std = run.error_stats()
        assert mean[-1] < 0.25 * mean[0]
        half = mean.size // 2
        assert mean[half:].mean() < mean[:half].mean()
        assert np.all(std >= 0) and np.all(np.isfinite(run.errors))
        # the prior error is the same for both (common random numbers)
    assert comp.cluster.errors[:, 0] == pytest.approx(comp.rvi[0].errors[:, 0])


def _one_landmark_errors(noise, runs=4000):
    one = small_doc()
    one["landmarks"] = one["landmarks"][:1]
    setup = rc.prepare(one)
    mean = setup.means[0]
    cams = np.array([mean + [20.0, 0.0, 0.0], mean + [0.0, 20.0, 0.0], mean + [0.0, 0.0, 25.0],
                     mean + [-14.0, -14.0, 0.0]])
    lms = np.zeros(4, dtype=int)
    err = rc.monte_carlo_errors(setup, cams, lms, runs=runs, seed=1, noise=noise)
    return err, rc._planning_covs(setup, cams, lms)[0]


def test_gaussian_noise_errors_match_the_filter_covariance():
    """y = x + N(0, Q) with x ~ N(x̂0, Σ0): the KF error is N(0, Σ_k), so E|e|^2 = tr Σ_k."""
    err, cov = _one_landmark_errors("gaussian")
    assert err.shape == (4000, 5)
    assert np.mean(err[:, -1] ** 2) == pytest.approx(np.trace(cov), rel=0.08)
    assert np.mean(err[:, 0] ** 2) == pytest.approx(3.0, rel=0.08)          # prior: tr I


def test_pixel_noise_errors_are_close_to_the_planning_model():
    """Pixel noise + eq. 19 at the *true* position: the viewing direction differs from the
    prior mean's by ~3 degrees, which tilts the depth cigar, so the planning-model Q is
    somewhat optimistic: E|e|^2 is above tr Σ_k, but of the same size."""
    err, cov = _one_landmark_errors("pixel")
    ratio = np.mean(err[:, -1] ** 2) / np.trace(cov)
    assert 1.0 < ratio < 2.0


def test_figures_are_written(comp, tmp_path):
    from planner_core.rvi_plots import plot_errors, plot_planning_cost, plot_trajectories
    paths = [tmp_path / n for n in ("a.png", "b.png", "c.png")]
    plot_trajectories(comp, paths[0])
    plot_errors(comp, paths[1])
    plot_planning_cost(comp, paths[2])
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_table_text(comp):
    text = format_table(rc.comparison_dict(comp))
    assert "cluster DP" in text and "RVI T=1" in text and "RVI T=3" in text
    assert "RVI time at T=3 / cluster DP time" in text


def test_cli_json_prints_one_object(tmp_path):
    path = tmp_path / "mini.yaml"
    path.write_text(yaml.safe_dump(small_doc()))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = cli.main(["compare-rvi", "--scenario", str(path), "--horizons", "1..2",
                           "--runs", "5", "--json", "--no-figures"])
    assert status == 0
    out = json.loads(buf.getvalue())                  # exactly one JSON document on stdout
    assert [r["horizon"] for r in out["rvi"]] == [1, 2]
    assert out["params"]["runs"] == 5


def test_cli_reports_bad_arguments(tmp_path, capsys):
    path = tmp_path / "mini.yaml"
    path.write_text(yaml.safe_dump(small_doc()))
    assert cli.main(["compare-rvi", "--scenario", str(path), "--horizons", "0..2"]) == 2
    assert "--horizons" in capsys.readouterr().err
    assert cli.main(["compare-rvi", "--scenario", str(path), "--runs", "0", "--no-figures"]) == 2
    assert cli.main(["compare-rvi", "--scenario", str(tmp_path / "missing.yaml")]) == 2


@pytest.mark.parametrize("text, expected", [("1..12", list(range(1, 13))), ("3", [3]),
                                            ("4,1,4", [1, 4]), (" 2 .. 3 ", [2, 3])])
def test_parse_horizons(text, expected):
    assert parse_horizons(text) == expected


@pytest.mark.parametrize("text", ["", "0", "a..b", "3..1", "-1,2", "1.5"])
def test_parse_horizons_rejects(text):
    with pytest.raises(PlannerConfigError):
        parse_horizons(text)


def test_bad_inputs_are_rejected():
    setup = rc.prepare(small_doc())
    cams, lms = np.zeros((1, 3)) + [0, 20, 0], np.zeros(1, dtype=int)
    with pytest.raises(PlannerConfigError):
        rc.monte_carlo_errors(setup, cams, lms, runs=3, noise="laplace")
    with pytest.raises(PlannerConfigError):
        rc.monte_carlo_errors(setup, cams, lms, runs=0)
    with pytest.raises(PlannerConfigError):
        rc.compare_rvi(small_doc(), horizons=[])
    with pytest.raises(PlannerConfigError):
        rc.run_cluster_dp(setup, start=[np.nan, 0.0, 0.0])
    with pytest.raises(PlannerConfigError):
        rc.rvi_problem(setup, range_band="everywhere")
    many = small_doc()
    many["landmarks"] = [{"id": i, "mean": [50.0 * i, 0.0, 0.0], "covariance": 1.0}
                         for i in range(17)]
    with pytest.raises(PlannerConfigError):
        rc.prepare(load_scenario(many))
