"""Policy bundles: round trip, corruption / tampering detection, atomic writing."""
import copy
import json
import os
import pathlib
import shutil
import subprocess
import sys
import types

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner_core import bundle_io
from planner_core.bundle import build_bundle, load_bundle
from planner_core.bundle_build import solve_cluster_job, solve_local_spec
from planner_core.bundle_io import canonical_json, encode_npz, manifest_digest, sha256_bytes
from planner_core.bundle_manifest import cluster_entry
from planner_core.errors import BundleError, PlannerConfigError

TINY = {
    "name": "tiny", "units": "m",
    "templates": {"ring": {"kind": "polar_grid", "shape": "semicircle", "r_min": 0.3,
                           "r_max": 0.5, "n_radii": 2, "step_deg": 45, "heading": 90,
                           "camera_height": 0.3}},
    "landmarks": [{"id": i, "mean": [x, y, 0.2], "covariance": 0.01, "name": f"b{i}"}
                  for i, (x, y) in zip((3, 1, 7, 2), [(0, 0), (1.5, 0), (0, 3), (1.5, 3)])],
    "sensor": {"camera": {"width": 54, "height": 43, "focal_px": 52.1, "baseline": 0.12},
               "pixel_cov": "P_r2"},
    "covariance": {"n_l": 4, "n_a": 2, "n_t": 8, "kappa_l": 6, "kappa_a": 4, "lambda_max": "auto"},
    "dp": {"rho": 0.01, "gamma": 0.9},
    "clustering": {"max_size": 3},
    "team": {"comm_range": 5.0, "step_length": 0.05,
             "robots": [{"id": "r1", "start": [0.7, 1.5], "pixel_cov": "P_r1"}]},
}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("bundles") / "tiny"
    bundle = build_bundle(TINY, out, workers=1, progress=False)
    return out, bundle


@pytest.fixture
def copy_of(built, tmp_path):
    dst = tmp_path / "b"
    shutil.copytree(built[0], dst)
    return dst


def _manifest(path):
    return json.loads((pathlib.Path(path) / "manifest.json").read_text())


def _write_manifest(path, doc, resign=True):
    if resign:
        try:
            doc["manifest_sha256"] = manifest_digest(doc)
        except ValueError:      # NaN cannot be written canonically: keep the old digest
            pass
    (pathlib.Path(path) / "manifest.json").write_text(json.dumps(doc, allow_nan=True))


def _edit(path, fn, resign=True):
    doc = _manifest(path)
    fn(doc)
    _write_manifest(path, doc, resign)


def _location(path):
    with pytest.raises(BundleError) as e:
        load_bundle(path)
    return e.value.location, str(e.value)


# ----------------------------------------------------------------------------- round trip

def test_round_trip(built):
    out, b = built
    again = load_bundle(out)
    assert again.manifest == b.manifest
    assert b.format_version == "1.0" and b.scenario_name == "tiny" and b.dimension == 2
    assert b.scenario.name == "tiny" and b.scenario.team.comm_range == 5.0
    np.testing.assert_array_equal(b.landmarks.ids, [3, 1, 7, 2])
    assert b.landmarks.names == ("b3", "b1", "b7", "b2")
    np.testing.assert_array_equal(b.landmarks.means[:, :2], [[0, 0], [1.5, 0], [0, 3], [1.5, 3]])
    np.testing.assert_array_equal(b.landmarks.covariances, np.tile(0.01 * np.eye(3), (4, 1, 1)))
    np.testing.assert_array_equal(b.landmarks.centers, b.landmarks.means[:, :2])
    # identical local spaces: solved once, shared by the four landmarks
    assert len(b.local_policies) == 1
    np.testing.assert_array_equal(b.landmarks.local_policy, 0)
    assert b.manifest["local_policies"][0]["landmark_ids"] == [3, 1, 7, 2]
    assert sorted(sorted(c.landmark_ids.tolist()) for c in b.clusters) == [[1, 3], [2, 7]]
    for c in b.clusters:
        assert len(c.trajectories) == len(c.entry_points)
        for j, t in enumerate(c.trajectories):
            assert t.entry_index == j
            np.testing.assert_array_equal(t.waypoints[0], c.entry_points[j])
            assert set(t.targets.tolist()) <= set(c.landmark_ids.tolist()) | {-1}
            assert t.length == pytest.approx(np.sum(np.linalg.norm(np.diff(t.waypoints, axis=0), axis=1)))
    assert b.params["team"]["robots"][0]["pixel_cov_name"] == "P_r1"
    assert b.cluster_of(7).id == b.cluster(b.cluster_of(7).id).id
    with pytest.raises(KeyError):
        b.cluster_of(99)
    assert b.landmarks.index(7) == 2


def test_bundle_matches_direct_solves(built):
    """The stored trajectories are exactly the cluster DP's, with global landmark ids."""
    _, b = built
    from planner_core.scenario import load_scenario
    from planner_core.bundle_build import LocalSpec
    s = load_scenario(TINY)
    lm = s.landmarks[0]
    spec = LocalSpec(s.template(lm.template), lm.heading_deg, 0.2, lm.covariance, s.sensor,
                     s.covariance, s.dp)
    ref, info = solve_local_spec(spec)
    pol = b.local_policies[0]
    np.testing.assert_array_equal(pol.policy, ref.policy)
    np.testing.assert_array_equal(pol.next_cov, ref.next_cov)
    np.testing.assert_array_equal(pol.value, ref.value)
    np.testing.assert_array_equal(pol.positions, ref.pose_space.positions)
    assert pol.prior_index == ref.prior_index and pol.stats["n_t"] == info["n_t"] == 8
    for c in b.clusters:
        rows = [b.landmarks.index(i) for i in c.landmark_ids]
        sol = solve_cluster_job([ref], [0] * len(rows), b.landmarks.centers[rows],
                                c.landmark_ids, 0.01, 0.9)
        np.testing.assert_array_equal(sol.entry_points, c.entry_points)
        for t, ref_t in zip(c.trajectories, sol.trajectories):
            np.testing.assert_array_equal(t.waypoints, ref_t.waypoints)
            glob = np.where(ref_t.targets >= 0, c.landmark_ids[np.clip(ref_t.targets, 0, None)], -1)
            np.testing.assert_array_equal(t.targets, glob)
            np.testing.assert_array_equal(t.observe, ref_t.observe)
            assert t.length == ref_t.length and t.value == ref_t.value


def test_cluster_entry_maps_local_targets_to_global_ids():
    """Hand-made ClusterSolution-like object (the cluster DP interface)."""
    traj = types.SimpleNamespace(entry_index=0, waypoints=np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0]]),
                                 targets=np.array([-1, 1, 0]), observe=np.array([False, True, True]),
                                 length=5.0, value=1.25, end_point=np.array([3.0, 4.0]), order=(1, 0))
    sol = types.SimpleNamespace(landmark_ids=np.array([40, 17]), entry_points=np.array([[0.0, 0.0]]),
                                trajectories=[traj], solve_seconds=0.5, n_phi_tables=2)
    entry = cluster_entry(6, sol)
    assert entry == {"id": 6, "landmark_ids": [40, 17], "entry_points": [[0.0, 0.0]],
                     "solve_seconds": 0.5, "n_phi_tables": 2,
                     "trajectories": [{"entry_index": 0, "waypoints": [[0.0, 0.0], [3.0, 4.0], [3.0, 4.0]],
                                       "targets": [-1, 17, 40], "observe": [False, True, True],
                                       "length": 5.0, "value": 1.25, "end_point": [3.0, 4.0],
                                       "order": [17, 40]}]}
    bad = types.SimpleNamespace(**{**vars(traj), "waypoints": np.array([[0.0, np.nan]])})
    from planner_core.errors import SolverError
    with pytest.raises(SolverError):
        cluster_entry(0, types.SimpleNamespace(**{**vars(sol), "trajectories": [bad]}))


def test_workers_do_not_change_the_result(built, tmp_path):
    b2 = build_bundle(TINY, tmp_path / "w2", workers=2, progress=False)
    _, b1 = built

    def strip(doc):
        doc = copy.deepcopy(doc)
        for k in ("created_utc", "timing", "manifest_sha256"):
            doc.pop(k)
        for p in doc["local_policies"]:
            p.pop("solve_seconds")
        for c in doc["clusters"]:
            c.pop("solve_seconds")
        return doc
    assert strip(b1.manifest) == strip(b2.manifest)
    assert b1.manifest["files"] == b2.manifest["files"]        # identical array bytes


def test_manifest_is_canonical_json(built):
    out, b = built
    text = (out / "manifest.json").read_text()
    assert text == canonical_json(b.manifest) + "\n"
    assert b.manifest["manifest_sha256"] == manifest_digest(b.manifest)
    rec = b.manifest["files"]["arrays/local_000.npz"]
    data = (out / "arrays" / "local_000.npz").read_bytes()
    assert rec == {"sha256": sha256_bytes(data), "bytes": len(data)}


def test_summary_text(built):
    text = built[1].summary()
    assert "landmarks: 4" in text and "clusters: 2 (sizes 2..2)" in text
    assert "local policies: 1" in text and "rho 0.01" in text and "gamma 0.9" in text
    assert text.count("entry points") == 2


def test_covariance_rules_reach_the_bundle(built, tmp_path):
    assert "direction_rule" not in built[1].manifest["params"]["covariance"]   # defaults
    doc = copy.deepcopy(TINY)
    doc["covariance"].update(direction_rule="uniform", rounding="log")
    b = build_bundle(doc, tmp_path / "rules", workers=1, progress=False)
    c = load_bundle(tmp_path / "rules").manifest["params"]["covariance"]
    assert (c["direction_rule"], c["rounding"]) == ("uniform", "log")
    # N_C = 1 + N_A N_L N_T with N_T directions at every level (area rule: fewer)
    assert b.manifest["local_policies"][0]["n_covariances"] == 1 + 2 * 4 * 8
    assert built[1].manifest["local_policies"][0]["n_covariances"] < 1 + 2 * 4 * 8
    assert "direction_rule uniform, rounding log" in b.summary()


def test_residual_weight_reaches_the_bundle_and_its_policy(tmp_path):
    doc = copy.deepcopy(TINY)
    doc["dp"].update(objective="running")
    plain = build_bundle(doc, tmp_path / "k0", workers=1, progress=False)
    doc["dp"].update(residual_weight=2.0)
    weighted = build_bundle(doc, tmp_path / "k2", workers=1, progress=False)
    params = load_bundle(tmp_path / "k2").manifest["params"]
    assert (params["objective"], params["residual_weight"]) == ("running", 2.0)
    assert "residual_weight" not in plain.manifest["params"]
    # the weight is solved for: every completing step costs 3x, so no value is higher and
    # the prior's values (which all still have to complete) are strictly lower
    v0, v2 = plain.local_policies[0].value, weighted.local_policies[0].value
    assert v0.shape == v2.shape and np.all(v2 <= v0 + 1e-12)
    prior = plain.local_policies[0].prior_index
    assert np.all(v2[:, prior] < v0[:, prior])


def test_bad_workers_and_scenario(tmp_path):
    with pytest.raises(PlannerConfigError) as e:
        build_bundle(TINY, tmp_path / "x", workers=0)
    assert e.value.field == "workers"
    with pytest.raises(PlannerConfigError) as e:
        build_bundle({**TINY, "dp": {"rho": 2.0, "gamma": 0.9}}, tmp_path / "x")
    assert e.value.field == "dp.rho"
    assert not (tmp_path / "x").exists()


# ----------------------------------------------------------------------------- corruption

def _truncate(path, rel, keep=0.5):
    f = path / rel
    data = f.read_bytes()
    f.write_bytes(data[: int(len(data) * keep)])


def _flip(path, rel, pos=None):
    f = path / rel
    data = bytearray(f.read_bytes())
    pos = len(data) // 2 if pos is None else pos
    data[pos] ^= 0x40
    f.write_bytes(bytes(data))


NPZ = "arrays/local_000.npz"


def test_truncated_npz(copy_of):
    _truncate(copy_of, NPZ)
    loc, msg = _location(copy_of)
    assert loc == NPZ and "truncated" in msg


def test_truncated_manifest(copy_of):
    _truncate(copy_of, "manifest.json", 0.7)
    loc, msg = _location(copy_of)
    assert loc == "manifest.json" and "not valid JSON" in msg


def test_empty_and_binary_manifest(copy_of):
    (copy_of / "manifest.json").write_bytes(b"")
    assert _location(copy_of)[0] == "manifest.json"
    (copy_of / "manifest.json").write_bytes(b"\xff\xfe{}")
    loc, msg = _location(copy_of)
    assert loc == "manifest.json" and "UTF-8" in msg


def test_flipped_byte_in_array(copy_of):
    _flip(copy_of, NPZ)
    loc, msg = _location(copy_of)
    assert loc == NPZ and "sha256" in msg


def test_missing_array_file(copy_of):
    (copy_of / NPZ).unlink()
    loc, msg = _location(copy_of)
    assert loc == NPZ and "missing" in msg


def test_missing_manifest_and_directory(copy_of, tmp_path):
    (copy_of / "manifest.json").unlink()
    loc, msg = _location(copy_of)
    assert loc == "manifest.json" and "missing" in msg
    loc, _ = _location(tmp_path / "nothing-here")
    assert loc.endswith("nothing-here")


def test_edited_json_value_is_caught_by_the_digest(copy_of):
    _edit(copy_of, lambda d: d["params"].__setitem__("rho", 0.02), resign=False)
    loc, msg = _location(copy_of)
    assert loc == "manifest.json:manifest_sha256" and "edited" in msg
    _edit(copy_of, lambda d: d["landmarks"][1].__setitem__("name", "renamed"), resign=False)
    assert _location(copy_of)[0] == "manifest.json:manifest_sha256"


def test_resigned_consistent_edit_loads(copy_of):
    """The digest is a checksum: a consistent edit with a recomputed digest is accepted."""
    _edit(copy_of, lambda d: d["landmarks"][1].__setitem__("name", "renamed"))
    assert load_bundle(copy_of).landmarks.names[1] == "renamed"


def _set_version(v):
    return lambda d: d.__setitem__("format_version", v)


def _waypoint_nan(d):
    d["clusters"][0]["trajectories"][1]["waypoints"][1][0] = float("nan")


def _missing_landmark(d):
    d["clusters"][0]["landmark_ids"][1] = 999


def _duplicate_landmark(d):
    d["clusters"][1]["landmark_ids"].append(d["clusters"][0]["landmark_ids"][0])


def _orphan_landmark(d):
    extra = copy.deepcopy(d["landmarks"][0])
    extra["id"] = 50
    d["landmarks"].append(extra)


def _length(d):
    d["clusters"][1]["trajectories"][2]["length"] += 0.5


def _entry_index(d):
    d["clusters"][0]["trajectories"][0]["entry_index"] = 1000


def _target(d):
    d["clusters"][0]["trajectories"][0]["targets"][1] = 12345


def _observe_none(d):
    t = d["clusters"][0]["trajectories"][0]
    t["targets"][0], t["observe"][0] = -1, True


def _start(d):
    d["clusters"][0]["trajectories"][3]["waypoints"][0][0] += 1.0


def _end(d):
    d["clusters"][0]["trajectories"][3]["end_point"][0] += 1.0


def _policy_ref(d):
    d["landmarks"][2]["local_policy"] = 3


def _unknown_key(d):
    d["bogus"] = 1


def _nested_unknown(d):
    d["clusters"][1]["trajectories"][0]["rewardz"] = []


def _string_for_number(d):
    d["clusters"][0]["trajectories"][0]["length"] = "1.0"


def _bool_for_int(d):
    d["clusters"][1]["id"] = True


def _dup_cluster_id(d):
    d["clusters"][1]["id"] = d["clusters"][0]["id"]


def _wrong_dim(d):
    d["clusters"][0]["entry_points"][2] = [0.0, 0.0, 0.0]


def _missing_traj(d):
    d["clusters"][1]["trajectories"].pop()


def _bad_cov(d):
    d["landmarks"][0]["covariance"] = [[1, 2, 0], [2, 1, 0], [0, 0, 1]]


def _bad_hash(d):
    d["files"][NPZ]["sha256"] = "xyz"


def _unlisted(d):
    d["local_policies"][0]["file"] = "arrays/other.npz"


def _scenario_doc(d):
    d["scenario"]["document"]["dp"]["gamma"] = 3


def _format(d):
    d["format"] = "something-else"


def _not_object(d):
    d.clear()


CASES = [
    (_set_version("2.0"), "manifest.json:format_version", "newer"),
    (_set_version("0.9"), "manifest.json:format_version", "no longer supported"),
    (_set_version("one"), "manifest.json:format_version", "MAJOR.MINOR"),
    (_format, "manifest.json:format", "not a 'dhc-policy-bundle'"),
    (_waypoint_nan, "manifest.json:clusters[0].trajectories[1].waypoints", "finite"),
    (_missing_landmark, "manifest.json:clusters[0].landmark_ids[1]", "landmark 999 does not exist"),
    (_duplicate_landmark, "manifest.json:clusters[1].landmark_ids[2]", "already in clusters[0]"),
    (_orphan_landmark, "manifest.json:landmarks[4].id", "in no cluster"),
    (_length, "manifest.json:clusters[1].trajectories[2].length", "segments sum"),
    (_entry_index, "manifest.json:clusters[0].trajectories[0].entry_index", "< the number of entry"),
    (_target, "manifest.json:clusters[0].trajectories[0].targets", "not a landmark of this cluster"),
    (_observe_none, "manifest.json:clusters[0].trajectories[0].observe", "target is -1"),
    (_start, "manifest.json:clusters[0].trajectories[3].waypoints", "not at entry point 3"),
    (_end, "manifest.json:clusters[0].trajectories[3].end_point", "last waypoint"),
    (_policy_ref, "manifest.json:landmarks[2].local_policy", "local_policies[3]"),
    (_unknown_key, "manifest.json:bogus", "unknown key"),
    (_nested_unknown, "manifest.json:clusters[1].trajectories[0].rewardz", "unknown key"),
    (_string_for_number, "manifest.json:clusters[0].trajectories[0].length", "number"),
    (_bool_for_int, "manifest.json:clusters[1].id", "integer"),
    (_dup_cluster_id, "manifest.json:clusters[1].id", "duplicate cluster id"),
    (_wrong_dim, "manifest.json:clusters[0].entry_points", "rectangular"),
    (_missing_traj, "manifest.json:clusters[1].trajectories", "trajectories for"),
    (_bad_cov, "manifest.json:landmarks[0].covariance", "positive definite"),
    (_bad_hash, f"manifest.json:files.{NPZ}.sha256", "does not match"),
    (_unlisted, "manifest.json:local_policies[0].file", "not listed in files"),
    (_scenario_doc, "manifest.json:scenario.document.dp.gamma", "< 1.0"),
    (_not_object, "manifest.json:format", "required key is missing"),
]


@pytest.mark.parametrize("resign", [True, False], ids=["resigned", "raw"])
@pytest.mark.parametrize("mutate,location,fragment", CASES, ids=[c[0].__name__ for c in CASES])
def test_bad_manifest_reports_first_problem_location(copy_of, mutate, location, fragment, resign):
    """Each problem is located precisely, whether or not the digest was recomputed."""
    _edit(copy_of, mutate, resign=resign)
    loc, msg = _location(copy_of)
    assert loc == location, msg
    assert fragment in msg


def test_manifest_must_be_an_object(copy_of):
    (copy_of / "manifest.json").write_text("[1, 2]")
    loc, msg = _location(copy_of)
    assert loc == "manifest.json:<root>" and "JSON object" in msg


def test_newer_minor_version_may_add_keys(copy_of):
    def newer(d):
        d["format_version"] = "1.7"
        d["future_section"] = {"x": 1}
        d["clusters"][0]["future_field"] = [1, 2]
    _edit(copy_of, newer)
    b = load_bundle(copy_of)
    assert b.format_version == "1.7" and len(b.clusters) == 2


def _replace_npz(path, arrays):
    data = encode_npz(arrays)
    (path / NPZ).write_bytes(data)
    _edit(path, lambda d: d["files"].__setitem__(NPZ, {"sha256": sha256_bytes(data), "bytes": len(data)}))


def test_consistently_hashed_but_wrong_arrays_are_rejected(copy_of, built):
    good = {k: np.array(v) for k, v in vars(built[1].local_policies[0]).items()
            if k in ("positions", "boundary", "policy", "next_cov", "info_reward", "value",
                     "cov_matrices", "visible")}
    missing = {k: v for k, v in good.items() if k != "value"}
    _replace_npz(copy_of, missing)
    loc, msg = _location(copy_of)
    assert loc == NPZ and "['value'] missing" in msg
    bad = dict(good, policy=good["policy"] + 1000)
    _replace_npz(copy_of, bad)
    loc, msg = _location(copy_of)
    assert loc == f"{NPZ}:policy" and "indices" in msg
    bad = dict(good, value=np.full_like(good["value"], np.nan))
    _replace_npz(copy_of, bad)
    assert _location(copy_of)[0] == f"{NPZ}:value"
    bad = dict(good, next_cov=good["next_cov"][:, :1])
    _replace_npz(copy_of, bad)
    assert _location(copy_of)[0] == f"{NPZ}:next_cov"


def test_pickled_npz_is_refused(copy_of, built):
    import io
    arrays = {k: np.array(getattr(built[1].local_policies[0], k)) for k in
              ("positions", "boundary", "policy", "next_cov", "info_reward", "value",
               "cov_matrices", "visible")}
    arrays["value"] = np.array([{"payload": 1}], dtype=object)      # needs pickle to load
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    (copy_of / NPZ).write_bytes(data)
    _edit(copy_of, lambda d: d["files"].__setitem__(NPZ, {"sha256": sha256_bytes(data), "bytes": len(data)}))
    loc, msg = _location(copy_of)
    assert loc == NPZ and "not a readable .npz" in msg and "pickle" in msg
    with pytest.raises(TypeError):
        encode_npz({"x": np.array([object()])})


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_flipped_byte_is_rejected_or_harmless(built, tmp_path, data):
    out, b = built
    dst = tmp_path / f"h{data.draw(st.integers(0, 10 ** 9))}"
    shutil.copytree(out, dst)
    rel = data.draw(st.sampled_from(["manifest.json", NPZ]))
    size = (dst / rel).stat().st_size
    pos = data.draw(st.integers(0, size - 1))
    mask = data.draw(st.integers(1, 255))
    raw = bytearray((dst / rel).read_bytes())
    raw[pos] ^= mask
    (dst / rel).write_bytes(bytes(raw))
    try:
        again = load_bundle(dst)
    except BundleError:
        pass
    else:   # only a change that leaves the content identical (e.g. trailing newline -> space)
        assert rel == "manifest.json" and again.manifest == b.manifest
    shutil.rmtree(dst)


# ----------------------------------------------------------------------------- atomic write

def _siblings(path):
    return sorted(p.name for p in path.parent.iterdir() if p.name != path.name)


def _tiny(rho):
    return {**TINY, "dp": {"rho": rho, "gamma": 0.9}}


def test_crash_during_array_write_keeps_previous_bundle(tmp_path, monkeypatch):
    out = tmp_path / "bundle"
    first = build_bundle(_tiny(0.01), out, workers=1, progress=False)
    before = (out / "manifest.json").read_bytes()

    def boom(path, arrays):
        raise OSError(28, "No space left on device (simulated)")
    monkeypatch.setattr(bundle_io, "_write_npz", boom)
    with pytest.raises(OSError, match="simulated"):
        build_bundle(_tiny(0.02), out, workers=1, progress=False)
    assert (out / "manifest.json").read_bytes() == before
    assert load_bundle(out).manifest == first.manifest
    assert _siblings(out) == []                      # no partial directory left behind


def test_crash_during_manifest_write_keeps_previous_bundle(tmp_path, monkeypatch):
    out = tmp_path / "bundle"
    first = build_bundle(_tiny(0.01), out, workers=1, progress=False)
    real = bundle_io._write_file

    def failing(path, data):
        if pathlib.Path(path).name == "manifest.json":
            real(path, data[: len(data) // 3])      # half-written, then the "crash"
            raise KeyboardInterrupt
        real(path, data)
    monkeypatch.setattr(bundle_io, "_write_file", failing)
    with pytest.raises(KeyboardInterrupt):
        build_bundle(_tiny(0.02), out, workers=1, progress=False)
    assert load_bundle(out).manifest == first.manifest
    assert _siblings(out) == []


def test_killed_writer_leaves_old_bundle_and_stale_temp_is_cleaned(tmp_path):
    out = tmp_path / "bundle"
    first = build_bundle(_tiny(0.01), out, workers=1, progress=False)
    code = f"""
import os, sys
from planner_core import bundle_io
from planner_core.bundle import build_bundle
def die(path, arrays):
    os._exit(17)                    # hard crash in the middle of writing the arrays
bundle_io._write_npz = die
build_bundle({_tiny(0.02)!r}, {str(out)!r}, workers=1, progress=False)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 17, proc.stderr
    assert load_bundle(out).manifest == first.manifest   # old bundle intact
    stale = _siblings(out)
    assert len(stale) == 1 and stale[0].startswith(".bundle.tmp-")
    with pytest.raises(BundleError):
        load_bundle(out.parent / stale[0])               # never mistaken for a bundle
    second = build_bundle(_tiny(0.02), out, workers=1, progress=False)
    assert second.params["rho"] == 0.02
    assert _siblings(out) == []                          # the dead writer's temp removed


def test_existing_bundle_is_replaced(tmp_path):
    out = tmp_path / "bundle"
    build_bundle(_tiny(0.01), out, workers=1, progress=False)
    (out / "arrays" / "stale.txt").write_text("left from before")
    b = build_bundle(_tiny(0.03), out, workers=1, progress=False)
    assert b.params["rho"] == 0.03 and load_bundle(out).params["rho"] == 0.03
    assert not (out / "arrays" / "stale.txt").exists()
    assert _siblings(out) == []


def test_replacement_without_renameat2(tmp_path, monkeypatch):
    out = tmp_path / "bundle"
    build_bundle(_tiny(0.01), out, workers=1, progress=False)
    monkeypatch.setattr(bundle_io, "_exchange", lambda a, b: False)
    b = build_bundle(_tiny(0.04), out, workers=1, progress=False)
    assert load_bundle(out).params["rho"] == 0.04 == b.params["rho"]
    assert _siblings(out) == []


def test_exchange_swaps_directories(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("A")
    (b / "x").write_text("B")
    if not bundle_io._exchange(a, b):
        pytest.skip("renameat2(RENAME_EXCHANGE) unsupported here")
    assert (a / "x").read_text() == "B" and (b / "x").read_text() == "A"


def test_refuses_to_replace_non_bundles(tmp_path):
    precious = tmp_path / "home"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    with pytest.raises(BundleError) as e:
        build_bundle(TINY, precious, workers=1, progress=False)
    assert "not a policy bundle" in str(e.value)
    assert (precious / "thesis.tex").read_text() == "do not delete"
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(BundleError):
        build_bundle(TINY, a_file, workers=1, progress=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert load_bundle(build_bundle(TINY, empty, workers=1, progress=False).path).scenario_name == "tiny"
    link = tmp_path / "link"
    os.symlink(empty, link)
    with pytest.raises(BundleError):
        build_bundle(TINY, link, workers=1, progress=False)


def test_write_bundle_dir_rejects_bad_names(tmp_path):
    with pytest.raises(ValueError):
        bundle_io.write_bundle_dir(tmp_path / "b", {}, {"../evil.npz": {"x": np.zeros(1)}})
    assert _siblings(tmp_path / "b") == []


def test_newer_minor_with_non_finite_extra_value_is_rejected(copy_of):
    def newer(d):
        d["format_version"] = "1.1"
        d["future"] = float("nan")
    _edit(copy_of, newer)
    loc, msg = _location(copy_of)
    assert loc == "manifest.json:manifest_sha256" and "cannot be verified" in msg


def test_three_dimensional_bundle_round_trip(tmp_path):
    """§VI-A shells (d = 3): 1 landmark, 1 cluster, entry points = the local boundary."""
    b = build_bundle("vi-a-single", tmp_path / "via", workers=1, progress=False)
    again = load_bundle(tmp_path / "via")
    assert again.manifest == b.manifest and b.dimension == 3
    (c,) = b.clusters
    (pol,) = b.local_policies
    assert pol.kind == "hemispherical_shells" and pol.positions.shape == (177, 3)
    assert pol.policy.shape == (177, 388) and pol.stats["n_t"] == 98
    assert pol.stats["lambda_max"] == 1.0
    np.testing.assert_allclose(np.sort(np.linalg.norm(pol.positions, axis=1))[[0, -1]], [20, 40])
    # one landmark: the cluster entry points are its local entry points (hull boundary)
    assert len(c.entry_points) == pol.boundary.size
    for t in c.trajectories:
        assert set(t.targets[t.observe].tolist()) == {0}
        assert np.all(t.waypoints[:, 2] > 0)            # upper hemisphere


def _die_in_worker(*args):
    os._exit(9)


def test_dead_worker_raises_solver_error(tmp_path, monkeypatch):
    from planner_core import bundle_build
    from planner_core.errors import SolverError
    monkeypatch.setattr(bundle_build, "solve_local_spec", _die_in_worker)
    with pytest.raises(SolverError, match="worker process died"):
        build_bundle(TINY, tmp_path / "b", workers=2, progress=False)
    assert not (tmp_path / "b").exists() and _siblings(tmp_path / "b") == []
