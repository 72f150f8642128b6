"""Validation of bundle manifests and array files into :class:`planner_core.bundle.Bundle`.

Checks, in this order, stopping at the first problem (one :class:`BundleError`):

1. ``manifest.json`` exists and is UTF-8 JSON (a truncated file fails here);
2. ``format`` and ``format_version`` (a newer major version is rejected before anything
   else, so the message says "upgrade" rather than listing unknown keys);
3. the schema: required keys, no unknown keys (unless the minor version is newer), types,
   shapes, finite numbers (``manifest.json:clusters[3].trajectories[2].waypoints``);
4. references and consistency: unique ids, every landmark in exactly one cluster,
   cluster landmark ids / targets / local-policy indices refer to existing items, entry
   indices in range, one trajectory per entry point starting at it, lengths equal to the
   sum of the segment lengths, end points equal to the last waypoint;
5. ``manifest_sha256`` against the digest of the manifest body (an edit that keeps the
   manifest valid is caught here);
6. every array file: present, size and sha256 as listed, loadable without pickle, the
   expected arrays with consistent shapes, dtypes, index ranges and finite values.
"""
import pathlib
import re

import numpy as np

from .bundle import (FORMAT_NAME, FORMAT_VERSION, Bundle, BundleCluster, BundleLandmarks,
                     BundleTrajectory, LocalPolicy)
from .bundle_io import ARRAY_NAME_RE, MANIFEST, manifest_digest, read_arrays, read_manifest
from .covariance_space import DIRECTION_RULES, MAX_EXACT_DEPTH, ROUNDINGS
from .local_dp import OBJECTIVES, OBSERVE
from .errors import BundleError, PlannerConfigError
from .schema import Node

__all__ = ["load_verified", "parse_manifest", "LOCAL_ARRAYS"]

_TOP = ("format", "format_version", "planner_version", "created_utc", "scenario", "params",
        "landmarks", "local_policies", "clusters", "timing", "files", "manifest_sha256")
#: Arrays of every local-policy file.
LOCAL_ARRAYS = ("positions", "boundary", "policy", "next_cov", "info_reward", "value",
                "cov_matrices", "visible")
_HEX64 = r"[0-9a-f]{64}"
#: Relative tolerance of the geometric consistency checks (lengths, start and end points).
GEOM_RTOL = 1e-6


def _error(path, message):
    return BundleError(f"{MANIFEST}:{path}", message)


def _opt_number(node, **bounds):
    return None if node.value is None else node.number(**bounds)


def _version(root):
    f = root.mapping(allow_unknown=True)
    fmt = root.get("format").string()
    if fmt != FORMAT_NAME:
        f["format"].fail(f"is {fmt!r}, not a {FORMAT_NAME!r}")
    vnode = root.get("format_version")
    text = vnode.string(max_len=32)
    m = re.fullmatch(r"(\d+)\.(\d+)", text)
    if not m:
        vnode.fail(f"must be 'MAJOR.MINOR', got {text!r}")
    major, minor = int(m.group(1)), int(m.group(2))
    if major > FORMAT_VERSION[0]:
        vnode.fail(f"bundle format {text} is newer than this planner supports "
                   f"({FORMAT_VERSION[0]}.x); upgrade planner_core or rebuild the bundle")
    if major < FORMAT_VERSION[0]:
        vnode.fail(f"bundle format {text} is no longer supported; rebuild the bundle")
    return text, minor > FORMAT_VERSION[1]


def _params(node, lenient):
    f = node.mapping(required=("units", "dimension", "rho", "gamma", "tolerance", "covariance",
                               "sensor", "clustering", "team", "outlines"),
                     optional=("objective", "observe", "allow_stay", "residual_weight"),
                     allow_unknown=lenient)
    if "objective" in f:
        f["objective"].string(choices=OBJECTIVES)
    if "observe" in f:
        f["observe"].string(choices=OBSERVE)
    if "allow_stay" in f:
        f["allow_stay"].boolean()
    if "residual_weight" in f:
        f["residual_weight"].number(lo=0.0)
    dim = f["dimension"].integer(lo=2, hi=3)
    f["units"].string(choices=("m", "baseline"))
    f["rho"].number(lo=0.0, hi=1.0)
    f["gamma"].number(lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    f["tolerance"].number(lo=0.0, lo_open=True)
    c = f["covariance"].mapping(required=("n_l", "n_a", "n_t", "kappa_l", "kappa_a",
                                          "lambda_max", "seed"),
                                optional=("direction_rule", "rounding", "exact_depth"),
                                allow_unknown=lenient)
    if "exact_depth" in c:
        c["exact_depth"].integer(lo=0, hi=MAX_EXACT_DEPTH)
    for k, choices in (("direction_rule", DIRECTION_RULES), ("rounding", ROUNDINGS)):
        if k in c:
            c[k].string(choices=choices)
    for k in ("n_l", "n_a"):
        c[k].integer(lo=1)
    c["seed"].integer(lo=0)
    c["n_t"].string() if isinstance(c["n_t"].value, str) else c["n_t"].integer(lo=1)
    c["kappa_l"].number(lo=0.0, lo_open=True)
    c["kappa_a"].number(lo=0.0, lo_open=True)
    (c["lambda_max"].string() if isinstance(c["lambda_max"].value, str)
     else c["lambda_max"].number(lo=0.0, lo_open=True))
    s = f["sensor"].mapping(required=("width", "height", "focal_px", "fov_deg", "baseline",
                                      "min_disparity_px", "pixel_cov", "pixel_cov_name"),
                            allow_unknown=lenient)
    s["width"].integer(lo=1)
    s["height"].integer(lo=1)
    s["focal_px"].number(lo=0.0, lo_open=True)
    _opt_number(s["fov_deg"], lo=0.0, hi=180.0, lo_open=True, hi_open=True)
    s["baseline"].number(lo=0.0, lo_open=True)
    s["min_disparity_px"].number(lo=0.0, lo_open=True)
    s["pixel_cov"].array((3, 3))
    s["pixel_cov_name"].string()
    k = f["clustering"].mapping(required=("max_size", "split", "axis"), allow_unknown=lenient)
    k["max_size"].integer(lo=2)
    k["split"].string()
    k["axis"].string()
    t = f["team"].mapping(required=("comm_range", "step_length", "robots"), allow_unknown=lenient)
    _opt_number(t["comm_range"], lo=0.0, lo_open=True)
    _opt_number(t["step_length"], lo=0.0, lo_open=True)
    for r in t["robots"].sequence():
        rf = r.mapping(required=("id", "start", "pixel_cov", "pixel_cov_name"), allow_unknown=lenient)
        rf["id"].string()
        rf["start"].array((dim,))
        if rf["pixel_cov"].value is not None:
            rf["pixel_cov"].array((3, 3))
            rf["pixel_cov_name"].string()
    for o in f["outlines"].sequence():
        of = o.mapping(required=("name", "closed", "points"), allow_unknown=lenient)
        of["name"].string()
        of["closed"].boolean()
        of["points"].array((None, 2))
    return dim


def _landmarks(node, dim, n_policies, lenient):
    items = node.sequence(min_len=1)
    rows, seen = [], {}
    for item in items:
        f = item.mapping(required=("id", "name", "color", "mean", "covariance", "template",
                                   "heading_deg", "local_policy", "center"), allow_unknown=lenient)
        lid = f["id"].integer(lo=0)
        if lid in seen:
            f["id"].fail(f"duplicate landmark id {lid} (also {seen[lid]})")
        seen[lid] = item.path
        cov = f["covariance"].array((3, 3))
        if not np.allclose(cov, cov.T, rtol=0, atol=1e-9 * max(1e-300, np.abs(cov).max())) \
                or np.linalg.eigvalsh(0.5 * (cov + cov.T))[0] <= 0:
            f["covariance"].fail("must be symmetric positive definite")
        pol = f["local_policy"].integer(lo=0)
        if pol >= n_policies:
            f["local_policy"].fail(f"refers to local_policies[{pol}], there are {n_policies}")
        heading = _opt_number(f["heading_deg"])
        rows.append(dict(id=lid, name=f["name"].string(), color=f["color"].string(),
                         mean=f["mean"].array((3,)), cov=cov, template=f["template"].string(),
                         heading=np.nan if heading is None else heading, policy=pol,
                         center=f["center"].array((dim,))))
    ids = np.array([r["id"] for r in rows], dtype=np.int64)
    lm = BundleLandmarks(
        ids=ids, names=tuple(r["name"] for r in rows), colors=tuple(r["color"] for r in rows),
        templates=tuple(r["template"] for r in rows),
        means=np.array([r["mean"] for r in rows]), covariances=np.array([r["cov"] for r in rows]),
        headings=np.array([r["heading"] for r in rows], dtype=float),
        local_policy=np.array([r["policy"] for r in rows], dtype=np.int64),
        centers=np.array([r["center"] for r in rows]).reshape(len(rows), dim))
    for a in (lm.ids, lm.means, lm.covariances, lm.headings, lm.local_policy, lm.centers):
        a.setflags(write=False)
    return lm, seen


def _local_policy_entries(node, dim, files, known_ids, lenient):
    out = []
    for i, item in enumerate(node.sequence(min_len=1)):
        f = item.mapping(required=("id", "file", "template", "kind", "dimension", "n_poses",
                                   "n_covariances", "n_t", "lambda_max", "prior_index",
                                   "k_bound", "iterations", "residual", "solve_seconds",
                                   "landmark_ids"), allow_unknown=lenient)
        if f["id"].integer(lo=0) != i:
            f["id"].fail(f"must equal its position {i}")
        rel = f["file"].string(pattern=ARRAY_NAME_RE)
        if rel not in files:
            f["file"].fail(f"{rel!r} is not listed in files")
        if f["dimension"].integer(lo=2, hi=3) != dim:
            f["dimension"].fail(f"must equal params.dimension ({dim})")
        n_w = f["n_poses"].integer(lo=1)
        n_c = f["n_covariances"].integer(lo=1)
        prior = f["prior_index"].integer(lo=0)
        if prior >= n_c:
            f["prior_index"].fail(f"must be < n_covariances ({n_c})")
        for k, lid in enumerate(f["landmark_ids"].sequence(min_len=1)):
            if lid.integer() not in known_ids:
                lid.fail(f"landmark {lid.value} does not exist")
        stats = dict(n_t=f["n_t"].integer(lo=1), lambda_max=f["lambda_max"].number(lo=0, lo_open=True),
                     iterations=f["iterations"].integer(lo=0), residual=f["residual"].number(lo=0),
                     solve_seconds=f["solve_seconds"].number(lo=0))
        out.append(dict(id=i, file=rel, template=f["template"].string(), kind=f["kind"].string(),
                        n_w=n_w, n_c=n_c, prior=prior, k_bound=f["k_bound"].integer(lo=0),
                        stats=stats, path=item.path))
    return out


def _trajectory(node, dim, entries, members, scale, lenient):
    f = node.mapping(required=("entry_index", "waypoints", "targets", "observe", "length", "value",
                               "end_point", "order"), allow_unknown=lenient)
    e = f["entry_index"].integer(lo=0)
    if e >= len(entries):
        f["entry_index"].fail(f"must be < the number of entry points ({len(entries)})")
    wp = f["waypoints"].array((None, dim))
    if len(wp) == 0:
        f["waypoints"].fail("must have at least one waypoint")
    targets = f["targets"].array((len(wp),), dtype=int)
    observe = f["observe"].array((len(wp),), dtype=bool)
    bad = [k for k, t in enumerate(targets) if t != -1 and int(t) not in members]
    if bad:
        f["targets"].fail(f"element {bad[0]} = {targets[bad[0]]} is not a landmark of this cluster")
    if np.any(observe & (targets < 0)):
        k = int(np.flatnonzero(observe & (targets < 0))[0])
        f["observe"].fail(f"element {k} observes but its target is -1")
    tol = GEOM_RTOL * scale
    if np.linalg.norm(wp[0] - entries[e]) > tol:
        f["waypoints"].fail(f"starts at {wp[0].tolist()}, not at entry point {e} "
                            f"{entries[e].tolist()}")
    length = f["length"].number(lo=0.0)
    seg = float(np.sum(np.linalg.norm(np.diff(wp, axis=0), axis=1)))
    if abs(seg - length) > tol + GEOM_RTOL * length:
        f["length"].fail(f"is {length!r} but the waypoints' segments sum to {seg!r}")
    end = f["end_point"].array((dim,))
    if np.linalg.norm(end - wp[-1]) > tol:
        f["end_point"].fail("differs from the last waypoint")
    order = f["order"].array((None,), dtype=int)
    for k, lid in enumerate(order):
        if int(lid) not in members:
            f["order"].fail(f"element {k} = {lid} is not a landmark of this cluster")
    if len(set(order.tolist())) != len(order):
        f["order"].fail("lists a landmark twice")
    for a in (wp, targets, observe, end):
        a.setflags(write=False)
    return BundleTrajectory(entry_index=e, waypoints=wp, targets=targets, observe=observe,
                            length=length, value=f["value"].number(), end_point=end,
                            order=tuple(int(x) for x in order))


def _clusters(node, dim, landmarks, lenient):
    known = {int(i): k for k, i in enumerate(landmarks.ids)}
    owner, seen_ids, out = {}, {}, []
    for item in node.sequence(min_len=1):
        f = item.mapping(required=("id", "landmark_ids", "entry_points", "trajectories",
                                   "solve_seconds", "n_phi_tables"), allow_unknown=lenient)
        cid = f["id"].integer(lo=0)
        if cid in seen_ids:
            f["id"].fail(f"duplicate cluster id {cid} (also {seen_ids[cid]})")
        seen_ids[cid] = item.path
        ids_node = f["landmark_ids"]
        for k, lnode in enumerate(ids_node.sequence(min_len=1)):
            lid = lnode.integer()
            if lid not in known:
                lnode.fail(f"landmark {lid} does not exist (not in landmarks)")
            if lid in owner:
                lnode.fail(f"landmark {lid} is already in {owner[lid]}")
            owner[lid] = item.path
        members = ids_node.array((None,), dtype=int)
        entries = f["entry_points"].array((None, dim))
        if len(entries) == 0:
            f["entry_points"].fail("must have at least one entry point")
        scale = 1.0 + float(np.max(np.abs(entries)))
        member_set = {int(x) for x in members}
        trajs = [_trajectory(t, dim, entries, member_set, scale, lenient)
                 for t in f["trajectories"].sequence()]
        if len(trajs) != len(entries):
            f["trajectories"].fail(f"has {len(trajs)} trajectories for {len(entries)} entry points")
        for j, t in enumerate(trajs):
            if t.entry_index != j:
                f["trajectories"].sequence()[j].get("entry_index").fail(
                    f"must be {j} (one trajectory per entry point, in order)")
        f["n_phi_tables"].integer(lo=0)
        members.setflags(write=False)
        entries.setflags(write=False)
        out.append(BundleCluster(id=cid, landmark_ids=members, entry_points=entries,
                                 trajectories=tuple(trajs),
                                 solve_seconds=f["solve_seconds"].number(lo=0.0)))
    for k, lid in enumerate(landmarks.ids):
        if int(lid) not in owner:
            raise _error(f"landmarks[{k}].id", f"landmark {int(lid)} is in no cluster")
    return tuple(out)


def _files(node, lenient):
    out = {}
    for rel, rec in node.mapping(allow_unknown=True).items():
        if not re.fullmatch(ARRAY_NAME_RE, rel):
            node.fail(f"bad file name {rel!r}", key=rel)
        r = rec.mapping(required=("sha256", "bytes"), allow_unknown=lenient)
        out[rel] = {"sha256": r["sha256"].string(pattern=_HEX64), "bytes": r["bytes"].integer(lo=0)}
    return out


def _scenario(node, lenient):
    f = node.mapping(required=("name", "source", "document"), allow_unknown=lenient)
    f["name"].string()
    f["source"].string()
    f["document"].mapping(allow_unknown=True)
    from .scenario import load_scenario  # noqa: PLC0415
    try:
        return load_scenario(f["document"].value)
    except PlannerConfigError as exc:
        raise _error(f"scenario.document.{exc.field}", str(exc).split(": ", 1)[-1]) from None


def parse_manifest(doc):
    """Validate a parsed manifest (steps 2-5 of the module docstring).

    Returns
    -------
    dict
        Keyword fields for :class:`Bundle` (without ``path`` and ``local_policies``) plus
        ``_policies`` (the local-policy entries to load) and ``_files``.
    """
    root = Node(doc, "", _error)
    if not isinstance(doc, dict):
        root.fail("the manifest must be a JSON object")
    version, lenient = _version(root)
    f = root.mapping(required=_TOP, allow_unknown=lenient)
    files = _files(f["files"], lenient)
    dim = _params(f["params"], lenient)
    n_pol = len(f["local_policies"].sequence(min_len=1))
    landmarks, _ = _landmarks(f["landmarks"], dim, n_pol, lenient)
    policies = _local_policy_entries(f["local_policies"], dim, files,
                                     {int(i) for i in landmarks.ids}, lenient)
    clusters = _clusters(f["clusters"], dim, landmarks, lenient)
    referenced = {p["file"] for p in policies}
    for rel in files:
        if rel not in referenced:
            f["files"].fail(f"{rel!r} is not used by any local policy", key=rel)
    timing = f["timing"].mapping(allow_unknown=True)
    for v in timing.values():
        v.number(lo=0.0)
    scenario = _scenario(f["scenario"], lenient)
    digest = f["manifest_sha256"].string(pattern=_HEX64)
    try:
        actual = manifest_digest(doc)
    except (ValueError, TypeError) as exc:     # non-finite numbers in unchecked extra keys
        f["manifest_sha256"].fail(f"cannot be verified: {exc}")
    if digest != actual:
        f["manifest_sha256"].fail("does not match the manifest content (manifest edited or "
                                  "corrupted)")
    return dict(format_version=version, planner_version=f["planner_version"].string(),
                created_utc=f["created_utc"].string(), scenario_name=f["scenario"].value["name"],
                scenario=scenario, params=doc["params"], landmarks=landmarks, clusters=clusters,
                timing=dict(doc["timing"]), manifest=doc, _policies=policies, _files=files)


def _check_local_arrays(entry, arrays, dim):
    rel, n_w, n_c = entry["file"], entry["n_w"], entry["n_c"]

    def fail(name, msg):
        raise BundleError(f"{rel}:{name}", msg)

    n = None
    expect = {"positions": ((n_w, dim), "f"), "boundary": ((None,), "i"),
              "policy": ((n_w, n_c), "i"), "next_cov": ((n_c, n_w), "i"),
              "info_reward": ((n_c, n_w), "f"), "value": ((n_w, n_c), "f"),
              "cov_matrices": ((n_c, None, None), "f"), "visible": ((n_w,), "b")}
    for name, (shape, kind) in expect.items():
        a = arrays[name]
        if a.dtype.kind != kind and not (kind == "i" and a.dtype.kind == "u"):
            fail(name, f"has dtype {a.dtype}, expected kind {kind!r}")
        if a.ndim != len(shape) or any(s is not None and s != g for s, g in zip(shape, a.shape)):
            fail(name, f"has shape {a.shape}, expected {shape}")
        if kind == "f" and not np.all(np.isfinite(a)):
            fail(name, "contains non-finite values")
    n = arrays["cov_matrices"].shape[1]
    if arrays["cov_matrices"].shape[2] != n or n not in (2, 3):
        fail("cov_matrices", f"has shape {arrays['cov_matrices'].shape}, expected (N_C, n, n)")
    for name, hi in (("boundary", n_w), ("policy", n_w), ("next_cov", n_c)):
        a = arrays[name]
        if a.size and (a.min() < 0 or a.max() >= hi):
            fail(name, f"indices must be in [0, {hi})")
    if arrays["boundary"].size == 0:
        fail("boundary", "is empty")
    if np.any(arrays["info_reward"] < 0):
        fail("info_reward", "must be >= 0")


def load_verified(path):
    """Read, verify and assemble a :class:`Bundle` (see the module docstring)."""
    root, doc = read_manifest(path)
    fields = parse_manifest(doc)
    policies, files = fields.pop("_policies"), fields.pop("_files")
    dim = int(doc["params"]["dimension"])
    loaded = []
    for entry in policies:
        arrays = read_arrays(root, entry["file"], files[entry["file"]], LOCAL_ARRAYS)
        _check_local_arrays(entry, arrays, dim)
        for a in arrays.values():
            a.setflags(write=False)
        loaded.append(LocalPolicy(id=entry["id"], template=entry["template"], kind=entry["kind"],
                                  prior_index=entry["prior"], k_bound=entry["k_bound"],
                                  stats=entry["stats"], **arrays))
    return Bundle(path=pathlib.Path(root).absolute(), local_policies=tuple(loaded), **fields)
