"""Scenario files: shipped scenarios, field-named validation errors, heading rules."""
import copy
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner_core.clustering import bisect_clusters
from planner_core.errors import PlannerConfigError
from planner_core.pose_spaces import polar_grid
from planner_core.scenario import (load_scenario, parse_yaml, resolve_headings,
                                   resolve_scenario_path, shipped_scenarios)
from planner_core.stereo import P_R1, P_R2

BASE = {
    "format": 1,
    "name": "unit",
    "units": "m",
    "templates": {
        "ring": {"kind": "polar_grid", "shape": "circle", "r_min": 0.3, "r_max": 0.5,
                 "n_radii": 3, "step_deg": 30, "heading": 0, "camera_height": 0.3},
        "sec": {"kind": "polar_grid", "shape": "section", "r_min": 0.3, "r_max": 0.5,
                "n_radii": 3, "step_deg": 30, "section_deg": 90, "heading": "face_center"},
    },
    "default_template": "ring",
    "landmarks": [
        {"id": 0, "name": "a", "color": "#ff0000", "mean": [0.0, 0.0, 0.2], "covariance": 0.01},
        {"id": 1, "mean": [2.0, 0.0, 0.2], "covariance": [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.01]],
         "template": "sec"},
        {"id": 5, "mean": [0.0, 2.0, 0.2], "covariance": 0.01, "template": "sec", "heading": 30},
    ],
    "sensor": {"camera": {"width": 54, "height": 43, "focal_px": 52.1, "baseline": 0.12},
               "pixel_cov": "P_r2"},
    "covariance": {"n_l": 4, "n_a": 2, "n_t": "twice_viewing_angles", "kappa_l": 6,
                   "kappa_a": 4, "lambda_max": "auto"},
    "dp": {"rho": 0.01, "gamma": 0.9},
    "team": {"comm_range": 10.0, "robots": [{"id": "r1", "start": [1, 1], "pixel_cov": "P_r1"}]},
}


def _doc(**changes):
    doc = copy.deepcopy(BASE)
    for path, value in changes.items():
        _set(doc, path, value)
    return doc


def _set(doc, path, value):
    keys = [int(k) if k.isdigit() else k for k in path.split("__")]
    node = doc
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


_DELETE = object()


def test_base_document_is_valid():
    s = load_scenario(_doc())
    assert s.name == "unit" and s.dimension == 2 and s.units == "m"
    assert [lm.id for lm in s.landmarks] == [0, 1, 5]
    np.testing.assert_array_equal(s.landmarks[0].covariance, 0.01 * np.eye(3))
    assert s.landmarks[1].covariance[1, 1] == 0.02
    assert s.landmarks[0].template == "ring" and s.landmarks[0].name == "a"
    assert s.landmarks[1].name == "L1" and s.landmarks[1].color == "gray"
    # face_center: landmark 1 at (2, 0), centroid (2/3, 2/3): direction (-4/3, 2/3)
    assert s.landmarks[1].heading_deg == pytest.approx(math.degrees(math.atan2(2 / 3, -4 / 3)))
    assert s.landmarks[1].heading_rule == "face_center"
    assert (s.landmarks[2].heading_deg, s.landmarks[2].heading_rule) == (30.0, "fixed")
    np.testing.assert_array_equal(s.sensor.pixel_cov, P_R2)
    assert s.team.robots[0].pixel_cov_name == "P_r1"
    np.testing.assert_array_equal(s.team.robots[0].pixel_cov, P_R1)
    assert s.covariance.n_t == "twice_viewing_angles" and s.covariance.lambda_max == "auto"
    assert s.dp.tolerance == 1e-9 and s.clustering.max_size == 9
    np.testing.assert_array_equal(s.means[:, :2], [[0, 0], [2, 0], [0, 2]])


def test_scenario_is_frozen_and_arrays_read_only():
    s = load_scenario(_doc())
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.landmarks[0].mean = np.zeros(3)
    with pytest.raises(ValueError):
        s.landmarks[0].mean[0] = 1.0


def test_document_is_echoed_unchanged_and_independent():
    doc = _doc()
    s = load_scenario(doc)
    assert s.document == doc
    doc["name"] = "changed"
    assert s.document["name"] == "unit"


@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_loads(name):
    assert name in ("vi-a-single", "vi-b-queens", "vi-b-queens-stereo", "vi-c-team", "vii-lab")
    s = load_scenario(name)
    assert s.name == name
    assert len(s.landmarks) >= 1
    assert str(resolve_scenario_path(name)).endswith(f"planner_core/scenarios/{name}.yaml")
    # by path too, with the same result
    assert load_scenario(resolve_scenario_path(name)).document == s.document


def test_shipped_list():
    assert shipped_scenarios() == ["vi-a-single", "vi-b-queens", "vi-b-queens-stereo", "vi-c-team",
                                   "vii-lab"]


def test_queens_stereo_differs_from_queens_only_in_the_planner_options():
    a, b = load_scenario("vi-b-queens"), load_scenario("vi-b-queens-stereo")
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(a.covariances, b.covariances)
    assert (a.dp.rho, a.dp.gamma) == (b.dp.rho, b.dp.gamma)
    assert (a.dp.objective, b.dp.objective) == ("paper", "running")
    assert (b.covariance.rounding, b.covariance.exact_depth) == ("cover", 1)
    assert a.covariance.exact_depth == 0
    assert (a.dp.residual_weight, b.dp.residual_weight) == (0.0, 3.0)


def test_optional_dp_and_covariance_keys_are_validated():
    doc = _doc()
    doc["dp"]["objective"] = "greedy"
    with pytest.raises(PlannerConfigError, match="dp.objective"):
        load_scenario(doc)
    doc = _doc()
    doc["dp"]["observe"] = "after"
    with pytest.raises(PlannerConfigError, match="dp.observe"):
        load_scenario(doc)
    doc = _doc()
    doc["covariance"]["exact_depth"] = 3
    with pytest.raises(PlannerConfigError, match="covariance.exact_depth"):
        load_scenario(doc)
    doc = _doc()
    doc["dp"].update({"observe": "origin", "allow_stay": False})
    doc["covariance"].update({"rounding": "cover", "exact_depth": 2})
    s = load_scenario(doc)
    assert (s.dp.observe, s.dp.allow_stay, s.covariance.exact_depth) == ("origin", False, 2)
    assert s.dp.residual_weight == 0.0


@pytest.mark.parametrize("value, objective, match", [
    (-1.0, "running", "dp.residual_weight"),
    ("much", "running", "dp.residual_weight"),
    (2.0, "paper", "dp.residual_weight: applies to 'objective: running' only"),
])
def test_residual_weight_is_validated_with_its_key(value, objective, match):
    doc = _doc()
    doc["dp"].update({"residual_weight": value, "objective": objective})
    with pytest.raises(PlannerConfigError, match=match):
        load_scenario(doc)


def test_residual_weight_reaches_the_manifest_only_when_set():
    from planner_core.bundle_manifest import scenario_params
    doc = _doc()
    assert "residual_weight" not in scenario_params(load_scenario(doc))
    doc["dp"].update({"residual_weight": 2.5, "objective": "running"})
    params = scenario_params(load_scenario(doc))
    assert (params["residual_weight"], params["objective"]) == (2.5, "running")


def test_vi_a_matches_the_paper_vi_a_preset():
    from planner_core.presets import get_preset
    s = load_scenario("vi-a-single")
    p = get_preset("paper-vi-a")
    (t,) = s.templates
    assert (t.kind, t.n_views, t.radii, t.seed) == ("hemispherical_shells", p.n_views,
                                                    tuple(p.radii), p.pose_seed)
    c = s.covariance
    assert (c.n_l, c.n_a, c.n_t, c.kappa_l, c.kappa_a, c.lambda_max, c.seed) == \
        (p.n_l, p.n_a, p.n_t, p.kappa_l, p.kappa_a, p.lambda_max, p.cov_seed)
    assert (s.dp.rho, s.dp.gamma) == (p.rho, p.gamma)
    np.testing.assert_array_equal(s.landmarks[0].covariance, np.asarray(p.prior_cov))
    np.testing.assert_array_equal(s.landmarks[0].mean, p.landmark)
    assert (s.sensor.width, s.sensor.height, s.sensor.fov_deg, s.sensor.baseline) == \
        (p.image_width, p.image_height, p.fov_deg, p.baseline)
    assert s.sensor.pixel_cov_name == p.pixel_cov
    assert s.sensor.focal_px == pytest.approx(512.0 / math.tan(math.radians(35.0)))


def test_vi_b_queens():
    s = load_scenario("vi-b-queens")
    assert len(s.landmarks) == 8 and s.dimension == 3
    assert (s.dp.gamma, s.dp.rho) == (0.999, 0.001)
    assert {o.name for o in s.outlines} >= {"Grand Bassin (octagon)", "Palais du Luxembourg"}
    octagon = next(o for o in s.outlines if o.name.startswith("Grand Bassin")).points
    assert octagon.shape == (8, 2)
    r = np.hypot(s.means[:, 0], s.means[:, 1])
    assert np.all(r > 60) and np.all(r < 120)       # on the terraces around the basin
    palace = next(o for o in s.outlines if o.name.startswith("Palais")).points
    assert palace[:, 1].min() > s.means[:, 1].max()   # the palace is north of every statue
    assert len(bisect_clusters(s.means, s.clustering.max_size)) == 1
    assert (s.covariance.direction_rule, s.covariance.rounding) == ("uniform", "log")


def test_vi_c_team():
    s = load_scenario("vi-c-team")
    assert len(s.landmarks) == 100 and s.dimension == 3
    m = s.means
    assert m[:, 0].min() >= 0 and m[:, 0].max() <= 3000 and m[:, 1].min() >= 0 \
        and m[:, 1].max() <= 1500 and np.all(m[:, 2] == 0)
    assert s.team.comm_range == 1500.0 and len(s.team.robots) == 8
    starts = np.array([r.start for r in s.team.robots])
    np.testing.assert_array_equal(starts[:, 1:], 0.0)       # bottom edge
    np.testing.assert_allclose(np.diff(starts[:, 0]), 375.0)
    # deterministic generator
    np.testing.assert_array_equal(load_scenario("vi-c-team").means, m)
    clusters = bisect_clusters(m, 9)
    # The paper reports 15 clusters; halving 100 landmarks until < 9 always gives 16.
    assert len(clusters) == 16 and max(len(c) for c in clusters) < 9
    assert len(bisect_clusters(m, 8, split="min_clusters")) == 15
    # §V: communication range larger than the largest cluster diameter (landmark means
    # plus the 40 m shells on both sides)
    diam = max(np.max(np.linalg.norm(m[c][:, None] - m[c][None], axis=-1)) for c in clusters)
    assert diam + 80.0 < s.team.comm_range


def test_vii_lab_parameters():
    s = load_scenario("vii-lab")
    assert len(s.landmarks) == 8 and s.dimension == 2
    assert {t.shape for t in s.templates} == {"section", "semicircle", "circle"}
    for t in s.templates:
        assert (t.r_min, t.r_max, t.n_radii, t.step_deg) == (0.30, 0.50, 5, 15.0)
    c = s.covariance
    assert (c.n_l, c.n_a, c.kappa_l, c.kappa_a, c.n_t) == (10, 3, 10, 7, "twice_viewing_angles")
    assert (s.dp.rho, s.dp.gamma) == (0.01, 0.9)
    assert (s.sensor.width, s.sensor.height) == (54, 43)
    np.testing.assert_array_equal(s.sensor.pixel_cov, P_R2)
    assert [r.id for r in s.team.robots] == ["r1", "r2"]
    assert [r.pixel_cov_name for r in s.team.robots] == ["P_r1", "P_r2"]
    assert len(set(lm.color for lm in s.landmarks)) == 8
    assert [len(c) for c in bisect_clusters(s.means[:, :2], s.clustering.max_size)] == [4, 4]


def _lab_workspaces(s):
    out = []
    for lm in s.landmarks:
        t = s.template(lm.template)
        out.append(polar_grid(lm.mean[:2], t.r_min, t.r_max, t.n_radii, t.step_deg, t.shape,
                              heading_deg=lm.heading_deg, section_deg=t.section_deg,
                              camera_height=t.camera_height))
    return out


def _in_region(points, ws, t, heading):
    """Whether points lie in the annular sector of a workspace (continuous region)."""
    rel = points - ws.center
    r = np.linalg.norm(rel, axis=1)
    span = {"circle": 360.0, "semicircle": 180.0, "section": t.section_deg}[t.shape]
    ang = (np.degrees(np.arctan2(rel[:, 1], rel[:, 0])) - heading + 180.0) % 360.0 - 180.0
    return (r >= t.r_min - 1e-9) & (r <= t.r_max + 1e-9) & (np.abs(ang) <= span / 2 + 1e-9)


def test_vii_lab_workspaces_are_disjoint_inside_the_square_and_clear_of_balls():
    s = load_scenario("vii-lab")
    spaces = _lab_workspaces(s)
    square = next(o for o in s.outlines if o.name == "lab square").points
    lo, hi = square.min(axis=0), square.max(axis=0)
    np.testing.assert_allclose(hi - lo, [2.2, 2.2])
    balls = s.means[:, :2]
    min_gap = np.inf
    for i, (lm, ws) in enumerate(zip(s.landmarks, spaces)):
        assert np.all(ws.positions >= lo - 1e-12) and np.all(ws.positions <= hi + 1e-12)
        for j, other in enumerate(spaces):
            if i == j:
                continue
            # every pose is at least 0.30 m from every ball
            assert np.min(np.linalg.norm(other.positions - balls[i], axis=1)) >= 0.30 - 1e-9
            gap = np.min(np.linalg.norm(ws.positions[:, None] - other.positions[None], axis=-1))
            min_gap = min(min_gap, gap)
            # no pose of one workspace inside the continuous region of another
            t = s.template(s.landmarks[j].template)
            assert not np.any(_in_region(ws.positions, other, t, s.landmarks[j].heading_deg))
    assert min_gap >= 0.05 - 1e-9
    for r in s.team.robots:     # starts are outside every workspace region
        for lm, ws in zip(s.landmarks, spaces):
            t = s.template(lm.template)
            assert not _in_region(r.start[None], ws, t, lm.heading_deg)[0]


def test_heading_rules():
    means = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    np.testing.assert_allclose(resolve_headings(means, "face_center"), [0.0, 180.0])
    np.testing.assert_allclose(resolve_headings(means, "away_from_neighbors"), [180.0, 0.0])
    # single landmark: at the centroid and without neighbours -> 0
    np.testing.assert_allclose(resolve_headings(means[:1], "face_center"), [0.0])
    np.testing.assert_allclose(resolve_headings(means[:1], "away_from_neighbors"), [0.0])
    three = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    # away from neighbours of the corner (0,0): along -(1,1) -> 225 degrees
    assert resolve_headings(three, "away_from_neighbors")[0] == pytest.approx(225.0)
    s = load_scenario(_doc(templates__ring__heading="away_from_neighbors"))
    assert s.landmarks[0].heading_rule == "away_from_neighbors"
    assert s.landmarks[0].heading_deg == pytest.approx(225.0)


def test_generator_and_radii_forms():
    doc = _doc(landmarks={"generate": {"count": 5, "seed": 3, "covariance": 2.0, "height": 1.5,
                                       "rectangle": {"x_min": 0, "x_max": 10, "y_min": -5,
                                                     "y_max": 5}}})
    s = load_scenario(doc)
    assert [lm.id for lm in s.landmarks] == [0, 1, 2, 3, 4]
    assert [lm.name for lm in s.landmarks] == ["L000", "L001", "L002", "L003", "L004"]
    m = s.means
    assert np.all((m[:, 0] >= 0) & (m[:, 0] <= 10) & (m[:, 1] >= -5) & (m[:, 1] <= 5))
    np.testing.assert_array_equal(m[:, 2], 1.5)
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(m[:, :2], rng.uniform([0, -5], [10, 5], size=(5, 2)))
    shells = {"kind": "hemispherical_shells", "n_views": 30, "radii": {"start": 2, "stop": 4, "num": 3}}
    s = load_scenario(_doc(templates={"sh": shells}, default_template="sh",
                           landmarks=[{"id": 0, "mean": [0, 0, 0], "covariance": 1.0}],
                           team=_DELETE))
    assert s.templates[0].radii == (2.0, 3.0, 4.0) and s.dimension == 3


def test_covariance_space_rules():
    c = load_scenario(_doc()).covariance
    assert (c.direction_rule, c.rounding) == ("area", "linear")      # the paper's rules
    c = load_scenario(_doc(covariance__direction_rule="uniform",
                           covariance__rounding="log")).covariance
    assert (c.direction_rule, c.rounding) == ("uniform", "log")
    for key, bad in (("direction_rule", "views"), ("rounding", "nearest"), ("rounding", 1)):
        with pytest.raises(PlannerConfigError) as e:
            load_scenario(_doc(**{f"covariance__{key}": bad}))
        assert e.value.field == f"covariance.{key}"


def test_yaml_reading():
    doc = parse_yaml("a: 1e-2\nb: 3\nc: [1.5, .5]\n")
    assert doc == {"a": 0.01, "b": 3, "c": [1.5, 0.5]}
    assert isinstance(doc["a"], float) and isinstance(doc["b"], int)
    with pytest.raises(PlannerConfigError) as e:
        parse_yaml("a: 1\nb: 2\na: 3\n")
    assert e.value.field == "line 3" and "duplicate key 'a'" in str(e.value)
    with pytest.raises(PlannerConfigError) as e:
        parse_yaml("a: [1, 2\n")
    assert e.value.field == "<yaml>"
    with pytest.raises(PlannerConfigError) as e:
        parse_yaml("x: 1\n? [1, 2]\n: 3\n")
    assert e.value.field == "line 2" and "unhashable" in str(e.value)
    with pytest.raises(PlannerConfigError) as e:       # dates are not plain data
        load_scenario({**BASE, "description": __import__("datetime").date(2020, 1, 1)})
    assert e.value.field == "description"


def test_yaml_file_errors(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: x\nname: y\n")
    with pytest.raises(PlannerConfigError) as e:
        load_scenario(p)
    assert e.value.field == "line 2"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(PlannerConfigError) as e:
        load_scenario(p)
    assert e.value.field == "scenario"
    with pytest.raises(PlannerConfigError) as e:
        load_scenario("no-such-scenario")
    assert e.value.field == "scenario" and "vii-lab" in str(e.value)
    with pytest.raises(PlannerConfigError) as e:
        load_scenario(tmp_path / "missing.yaml")
    assert e.value.field == "scenario"


NOT_PD = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
NOT_SYM = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
BAD = [
    # (changes, expected field, message fragment)
    ({"rhoo": 1}, "rhoo", "unknown key"),
    ({"dp__rh0": 0.1}, "dp.rh0", "unknown key"),
    ({"landmarks__0__colour": "red"}, "landmarks[0].colour", "unknown key"),
    ({"templates__ring__radius": 1}, "templates.ring.radius", "unknown key"),
    ({"landmarks__1__covariance": NOT_PD}, "landmarks[1].covariance", "positive definite"),
    ({"landmarks__1__covariance": NOT_SYM}, "landmarks[1].covariance", "symmetric"),
    ({"landmarks__1__covariance": [[1, 0], [0, 1]]}, "landmarks[1].covariance", "shape"),
    ({"landmarks__0__covariance": -1.0}, "landmarks[0].covariance", "> 0.0"),
    ({"landmarks__0__covariance": 0.0}, "landmarks[0].covariance", "> 0.0"),
    ({"landmarks__0__covariance": float("nan")}, "landmarks[0].covariance", "finite"),
    ({"dp__gamma": 1.0}, "dp.gamma", "< 1.0"),
    ({"dp__gamma": 0.0}, "dp.gamma", "> 0.0"),
    ({"dp__gamma": 1.5}, "dp.gamma", "< 1.0"),
    ({"dp__rho": -0.1}, "dp.rho", ">= 0.0"),
    ({"dp__rho": 1.1}, "dp.rho", "<= 1.0"),
    ({"dp__rho": float("nan")}, "dp.rho", "finite"),
    ({"dp__rho": "0.1"}, "dp.rho", "number"),
    ({"dp__rho": True}, "dp.rho", "number"),
    ({"dp__tolerance": 0}, "dp.tolerance", "> 0.0"),
    ({"dp__gamma": _DELETE}, "dp.gamma", "required"),
    ({"sensor": _DELETE}, "sensor", "required"),
    ({"covariance__n_l": True}, "covariance.n_l", "integer"),
    ({"covariance__n_l": 0}, "covariance.n_l", ">= 1"),
    ({"covariance__n_a": 2.5}, "covariance.n_a", "integer"),
    ({"covariance__kappa_l": -1}, "covariance.kappa_l", "> 0.0"),
    ({"covariance__n_t": "twice"}, "covariance.n_t", "one of"),
    ({"covariance__lambda_max": "max"}, "covariance.lambda_max", "one of"),
    ({"covariance__lambda_max": 0}, "covariance.lambda_max", "> 0.0"),
    ({"landmarks__2__id": 1}, "landmarks[2].id", "duplicate landmark id 1"),
    ({"landmarks__0__id": -3}, "landmarks[0].id", ">= 0"),
    ({"landmarks__0__mean": [0, 0]}, "landmarks[0].mean", "shape"),
    ({"landmarks__0__mean": [0, float("inf"), 0]}, "landmarks[0].mean", "finite"),
    ({"landmarks__0__mean": "here"}, "landmarks[0].mean", "array"),
    ({"landmarks__0__template": "rng"}, "landmarks[0].template", "unknown template 'rng'"),
    ({"landmarks__0__color": "Red!"}, "landmarks[0].color", "does not match"),
    ({"landmarks__2__heading": "north"}, "landmarks[2].heading", "one of"),
    ({"landmarks": []}, "landmarks", "at least 1"),
    ({"landmarks": {"random": {}}}, "landmarks.random", "unknown key"),
    ({"default_template": "nope"}, "default_template", "unknown template"),
    ({"default_template": _DELETE}, "landmarks[0].template", "no default_template"),
    ({"templates__ring__kind": "cube"}, "templates.ring.kind", "one of"),
    ({"templates__ring__shape": "square"}, "templates.ring.shape", "one of"),
    ({"templates__ring__r_max": 0.2}, "templates.ring.r_max", ">= 0.3"),
    ({"templates__ring__r_min": 0}, "templates.ring.r_min", "> 0.0"),
    ({"templates__ring__n_radii": 0}, "templates.ring.n_radii", ">= 1"),
    ({"templates__ring__step_deg": 0}, "templates.ring.step_deg", "> 0.0"),
    ({"templates__ring__section_deg": 90}, "templates.ring.section_deg", "only applies"),
    ({"templates__sec__section_deg": 400}, "templates.sec.section_deg", "<= 360"),
    ({"templates__ring__camera_height": -1}, "templates.ring.camera_height", ">= 0.0"),
    ({"templates__sh": {"kind": "hemispherical_shells", "n_views": 10, "radii": [1, 2]}},
     "templates.sh.kind", "same dimension"),
    ({"templates__sh": {"kind": "hemispherical_shells", "n_views": 10, "radii": [2, 1]}},
     "templates.sh.radii", "increasing"),
    ({"templates__sh": {"kind": "hemispherical_shells", "n_views": 1, "radii": [1, 2]}},
     "templates.sh.n_views", "number of shells"),
    ({"templates": {}}, "templates", "at least one template"),
    ({"templates__bad name": BASE["templates"]["ring"]}, "templates.bad name", "must match"),
    ({"sensor__camera__fov_deg": 60}, "sensor.camera", "exactly one"),
    ({"sensor__camera__focal_px": _DELETE}, "sensor.camera", "exactly one"),
    ({"sensor__camera__focal_px": _DELETE, "sensor__camera__fov_deg": 200},
     "sensor.camera.fov_deg", "< 180"),
    ({"sensor__camera__width": 0}, "sensor.camera.width", ">= 1"),
    ({"sensor__camera__baseline": -0.1}, "sensor.camera.baseline", "> 0.0"),
    ({"sensor__pixel_cov": "P_r3"}, "sensor.pixel_cov", "one of"),
    ({"sensor__pixel_cov": NOT_PD}, "sensor.pixel_cov", "positive definite"),
    ({"clustering": {"max_size": 1}}, "clustering.max_size", ">= 2"),
    ({"clustering": {"split": "thirds"}}, "clustering.split", "one of"),
    ({"team__robots": [{"id": "r1", "start": [0, 0]}, {"id": "r1", "start": [1, 1]}]},
     "team.robots[1].id", "duplicate robot id"),
    ({"team__robots__0__start": [0, 0, 0]}, "team.robots[0].start", "shape"),
    ({"team__comm_range": 0}, "team.comm_range", "> 0.0"),
    ({"format": 2}, "format", "newer"),
    ({"name": "My Scenario"}, "name", "does not match"),
    ({"units": "feet"}, "units", "one of"),
    ({"outlines": [{"name": "o", "points": [[0, 0]]}]}, "outlines[0].points", "at least 2"),
    ({"outlines": [{"name": "o", "points": [[0, 0], [1, 1]], "closed": "yes"}]},
     "outlines[0].closed", "true or false"),
]


@pytest.mark.parametrize("changes,field,fragment", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_values_name_their_field(changes, field, fragment):
    with pytest.raises(PlannerConfigError) as e:
        load_scenario(_doc(**changes))
    assert e.value.field == field, str(e.value)
    assert fragment in str(e.value)


def test_generator_errors():
    gen = {"count": 5, "seed": 1, "covariance": 1.0,
           "rectangle": {"x_min": 0, "x_max": 10, "y_min": 0, "y_max": 10}}
    for change, field in ((("count", 0), "landmarks.generate.count"),
                          (("seed", -1), "landmarks.generate.seed"),
                          (("rectangle", {"x_min": 5, "x_max": 5, "y_min": 0, "y_max": 1}),
                           "landmarks.generate.rectangle.x_max"),
                          (("template", "zz"), "landmarks.generate.template"),
                          (("counts", 3), "landmarks.generate.counts")):
        g = dict(gen)
        g[change[0]] = change[1]
        with pytest.raises(PlannerConfigError) as e:
            load_scenario(_doc(landmarks={"generate": g}))
        assert e.value.field == field


def test_root_must_be_a_mapping():
    for doc in ([], "text", 3):
        with pytest.raises(PlannerConfigError) as e:
            from planner_core.scenario_parse import parse_document
            from planner_core.schema import Node
            parse_document(Node(doc, "", PlannerConfigError))
        assert e.value.field == "<root>"


def test_heading_override_requires_polar_grid():
    shells = {"kind": "hemispherical_shells", "n_views": 10, "radii": [1, 2]}
    doc = _doc(templates={"sh": shells}, default_template="sh", team=_DELETE,
               landmarks=[{"id": 0, "mean": [0, 0, 0], "covariance": 1.0, "heading": 10}])
    with pytest.raises(PlannerConfigError) as e:
        load_scenario(doc)
    assert e.value.field == "landmarks[0].heading"


# Any JSON-like value put anywhere in a valid document: a clean load or one typed error.
_json = st.recursive(st.none() | st.booleans() | st.integers(-10, 10)
                     | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=5),
                     lambda ch: st.lists(ch, max_size=4) | st.dictionaries(st.text(max_size=4), ch, max_size=3),
                     max_leaves=8)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


_ALL_PATHS = [p for p in _paths(BASE) if p]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(_ALL_PATHS), _json)
def test_garbage_anywhere_raises_only_planner_config_errors(path, value):
    doc = copy.deepcopy(BASE)
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    try:
        s = load_scenario(doc)
    except PlannerConfigError as exc:
        assert exc.field
    else:
        assert s.name


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=80) | st.text(alphabet="{}[]:,-?&*!|>'\"%@ \n\tab1.e~", max_size=60))
def test_garbage_yaml_text_raises_only_planner_config_errors(text):
    try:
        doc = parse_yaml(text)
        load_scenario(doc if isinstance(doc, dict) else {"doc": doc})
    except PlannerConfigError:
        pass
