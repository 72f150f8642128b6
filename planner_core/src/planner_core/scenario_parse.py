"""Validation of scenario documents into the dataclasses of :mod:`planner_core.scenario`.

Every function takes a :class:`~planner_core.schema.Node` (a value and its dotted path)
and raises :class:`~planner_core.errors.PlannerConfigError` naming the path of the first
bad value. See :mod:`planner_core.scenario` for the format.
"""
import re

import numpy as np

from .covariance_space import DIRECTION_RULES, MAX_EXACT_DEPTH, ROUNDINGS
from .local_dp import OBJECTIVES, OBSERVE
from .scenario import (FORMAT_VERSION, HEADING_RULES, NAMED_PIXEL_COVS, TWICE_VIEWING_ANGLES,
                       _COLOR_RE, _NAME_RE, _TEMPLATE_RE, ClusteringSpec, CovarianceSpec, DPSpec,
                       LandmarkPrior, Outline, PolarGridTemplate, RobotSpec, SensorSpec,
                       ShellsTemplate, TeamSpec, _ro, resolve_headings)

__all__ = ["parse_document", "spd_matrix"]

_TOP = ("format", "name", "description", "units", "landmarks", "default_template", "templates",
        "sensor", "covariance", "dp", "clustering", "team", "outlines", "layout")
_REQUIRED_TOP = ("name", "landmarks", "templates", "sensor", "covariance", "dp")
#: Largest number of landmarks a generator may produce.
MAX_GENERATED = 100_000


def spd_matrix(node, n=3, allow_scalar=False):
    """A symmetric positive definite ``(n, n)`` matrix (or a positive scalar times I)."""
    if allow_scalar and not isinstance(node.value, (list, tuple)):
        beta = node.number(lo=0.0, lo_open=True)
        return _ro(beta * np.eye(n))
    a = np.array(node.array((n, n)))
    scale = max(float(np.abs(a).max()), 1e-300)
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-9 * scale):
        node.fail("must be symmetric")
    a = 0.5 * (a + a.T)
    if float(np.linalg.eigvalsh(a)[0]) <= 1e-12 * scale:
        node.fail(f"must be positive definite (smallest eigenvalue {np.linalg.eigvalsh(a)[0]:.3g})")
    return _ro(a)


def _pixel_cov(node):
    if isinstance(node.value, str):
        name = node.string(choices=tuple(NAMED_PIXEL_COVS))
        return _ro(NAMED_PIXEL_COVS[name]), name
    return spd_matrix(node), "explicit"


def _heading(node):
    if isinstance(node.value, str):
        return node.string(choices=HEADING_RULES)
    return node.number() % 360.0


def _template(name, node):
    kind = node.get("kind").string(choices=("hemispherical_shells", "polar_grid"))
    if kind == "hemispherical_shells":
        f = node.mapping(required=("kind", "n_views", "radii"), optional=("seed",))
        radii_node = f["radii"]
        if isinstance(radii_node.value, dict):
            r = radii_node.mapping(required=("start", "stop", "num"))
            start = r["start"].number(lo=0.0, lo_open=True)
            stop = r["stop"].number(lo=start)
            num = r["num"].integer(lo=1, hi=1000)
            if num > 1 and stop <= start:
                r["stop"].fail("must be > start when num > 1")
            radii = np.linspace(start, stop, num)
        else:
            radii = radii_node.array((None,), lo=0.0)
            if radii.size == 0 or np.any(radii <= 0) or np.any(np.diff(radii) <= 0):
                radii_node.fail("must be a non-empty increasing list of positive radii")
        n_views = f["n_views"].integer(lo=1, hi=1_000_000)
        if n_views < len(radii):
            f["n_views"].fail(f"must be >= the number of shells ({len(radii)})")
        seed = f["seed"].integer(lo=0) if "seed" in f else 0
        return ShellsTemplate(name=name, n_views=n_views, radii=tuple(float(x) for x in radii),
                              seed=seed)
    f = node.mapping(required=("kind", "shape", "r_min", "r_max", "n_radii", "step_deg"),
                     optional=("heading", "section_deg", "camera_height"))
    shape = f["shape"].string(choices=("section", "semicircle", "circle"))
    r_min = f["r_min"].number(lo=0.0, lo_open=True)
    r_max = f["r_max"].number(lo=r_min)
    n_radii = f["n_radii"].integer(lo=1, hi=10_000)
    if n_radii > 1 and r_max <= r_min:
        f["r_max"].fail("must be > r_min when n_radii > 1")
    step = f["step_deg"].number(lo=0.0, hi=360.0, lo_open=True)
    if "section_deg" in f and shape != "section":
        f["section_deg"].fail(f"only applies to shape 'section', not {shape!r}")
    section = f["section_deg"].number(lo=0.0, hi=360.0, lo_open=True) if "section_deg" in f else 90.0
    heading = _heading(f["heading"]) if "heading" in f else 0.0
    height = f["camera_height"].number(lo=0.0) if "camera_height" in f else 0.0
    return PolarGridTemplate(name=name, shape=shape, r_min=r_min, r_max=r_max, n_radii=n_radii,
                             step_deg=step, heading=heading, section_deg=section,
                             camera_height=height)


def _templates(node):
    f = node.mapping(allow_unknown=True)
    if not f:
        node.fail("must define at least one template")
    out = []
    for name, sub in f.items():
        if not isinstance(name, str) or not re.fullmatch(_TEMPLATE_RE, name):
            node.fail(f"template name {name!r} must match {_TEMPLATE_RE}", key=name)
        out.append(_template(name, sub))
    dims = {t.dimension for t in out}
    if len(dims) > 1:
        bad = next(t for t in out if t.dimension != out[0].dimension)
        f[bad.name].fail("all templates must have the same dimension (polar grids are planar, "
                         "shells 3-D)", key="kind")
    return tuple(out)


def _sensor(node):
    f = node.mapping(required=("camera", "pixel_cov"))
    c = f["camera"].mapping(required=("width", "height", "baseline"),
                            optional=("fov_deg", "focal_px", "min_disparity_px"))
    width = c["width"].integer(lo=1, hi=1_000_000)
    height = c["height"].integer(lo=1, hi=1_000_000)
    if ("fov_deg" in c) == ("focal_px" in c):
        f["camera"].fail("give exactly one of fov_deg or focal_px")
    if "fov_deg" in c:
        fov = c["fov_deg"].number(lo=0.0, hi=180.0, lo_open=True, hi_open=True)
        focal = (width / 2.0) / np.tan(np.deg2rad(fov) / 2.0)
    else:
        fov, focal = None, c["focal_px"].number(lo=0.0, lo_open=True)
    baseline = c["baseline"].number(lo=0.0, lo_open=True)
    min_disp = c["min_disparity_px"].number(lo=0.0, lo_open=True) if "min_disparity_px" in c else 0.5
    pixel_cov, pname = _pixel_cov(f["pixel_cov"])
    return SensorSpec(width=width, height=height, focal_px=float(focal), fov_deg=fov,
                      baseline=baseline, min_disparity_px=min_disp, pixel_cov=pixel_cov,
                      pixel_cov_name=pname)


def _covariance(node):
    f = node.mapping(required=("n_l", "n_a", "n_t", "kappa_l", "kappa_a", "lambda_max"),
                     optional=("seed", "direction_rule", "rounding", "exact_depth"))
    n_t = (f["n_t"].string(choices=(TWICE_VIEWING_ANGLES,)) if isinstance(f["n_t"].value, str)
           else f["n_t"].integer(lo=1, hi=100_000))
    lam = (f["lambda_max"].string(choices=("auto",)) if isinstance(f["lambda_max"].value, str)
           else f["lambda_max"].number(lo=0.0, lo_open=True))
    return CovarianceSpec(n_l=f["n_l"].integer(lo=1, hi=1000), n_a=f["n_a"].integer(lo=1, hi=1000),
                          n_t=n_t, kappa_l=f["kappa_l"].number(lo=0.0, lo_open=True),
                          kappa_a=f["kappa_a"].number(lo=0.0, lo_open=True), lambda_max=lam,
                          seed=f["seed"].integer(lo=0) if "seed" in f else 0,
                          direction_rule=(f["direction_rule"].string(choices=DIRECTION_RULES)
                                          if "direction_rule" in f else "area"),
                          rounding=(f["rounding"].string(choices=ROUNDINGS)
                                    if "rounding" in f else "linear"),
                          exact_depth=(f["exact_depth"].integer(lo=0, hi=MAX_EXACT_DEPTH)
                                       if "exact_depth" in f else 0))


def _dp(node):
    f = node.mapping(required=("rho", "gamma"),
                     optional=("tolerance", "objective", "observe", "allow_stay",
                               "residual_weight"))
    tol = f["tolerance"].number(lo=0.0, hi=1.0, lo_open=True) if "tolerance" in f else 1e-9
    objective = f["objective"].string(choices=OBJECTIVES) if "objective" in f else "paper"
    observe = f["observe"].string(choices=OBSERVE) if "observe" in f else "destination"
    allow_stay = f["allow_stay"].boolean() if "allow_stay" in f else True
    kappa = f["residual_weight"].number(lo=0.0) if "residual_weight" in f else 0.0
    if kappa and objective != "running":
        f["residual_weight"].fail("applies to 'objective: running' only")
    return DPSpec(rho=f["rho"].number(lo=0.0, hi=1.0),
                  gamma=f["gamma"].number(lo=0.0, hi=1.0, lo_open=True, hi_open=True),
                  tolerance=tol, objective=objective, observe=observe, allow_stay=allow_stay,
                  residual_weight=kappa)


def _clustering(node):
    f = node.mapping(optional=("max_size", "split", "axis"))
    return ClusteringSpec(
        max_size=f["max_size"].integer(lo=2, hi=17) if "max_size" in f else 9,
        split=f["split"].string(choices=("halves", "min_clusters")) if "split" in f else "halves",
        axis=f["axis"].string(choices=("principal", "extent")) if "axis" in f else "principal")


def _landmark_common(parent, f, default_template, templates):
    """Covariance, template, colour shared by explicit and generated landmarks."""
    cov = spd_matrix(f["covariance"], allow_scalar=True)
    if "template" in f:
        tname = f["template"].string()
        if tname not in templates:
            f["template"].fail(f"unknown template {tname!r} (defined: {', '.join(sorted(templates))})")
    elif default_template is None:
        parent.fail("no template given and no default_template", key="template")
    else:
        tname = default_template
    color = f["color"].string(pattern=_COLOR_RE, max_len=64) if "color" in f else "gray"
    return cov, tname, color


def _landmarks(node, default_template, templates):
    """List of (LandmarkPrior fields, heading node or None)."""
    items = []
    if isinstance(node.value, dict):
        g = node.mapping(required=("generate",))["generate"]
        f = g.mapping(required=("count", "rectangle", "seed", "covariance"),
                      optional=("height", "template", "color"))
        count = f["count"].integer(lo=1, hi=MAX_GENERATED)
        r = f["rectangle"].mapping(required=("x_min", "x_max", "y_min", "y_max"))
        x0 = r["x_min"].number()
        x1 = r["x_max"].number(lo=x0, lo_open=True)
        y0 = r["y_min"].number()
        y1 = r["y_max"].number(lo=y0, lo_open=True)
        height = f["height"].number() if "height" in f else 0.0
        rng = np.random.default_rng(f["seed"].integer(lo=0))
        xy = rng.uniform([x0, y0], [x1, y1], size=(count, 2))
        cov, tname, color = _landmark_common(g, f, default_template, templates)
        for i in range(count):
            items.append((dict(id=i, name=f"L{i:03d}", color=color,
                               mean=_ro([xy[i, 0], xy[i, 1], height]), covariance=cov,
                               template=tname), None))
        return items
    seen = {}
    for item in node.sequence(min_len=1):
        f = item.mapping(required=("id", "mean", "covariance"),
                         optional=("name", "color", "template", "heading"))
        lid = f["id"].integer(lo=0, hi=2 ** 31 - 1)
        if lid in seen:
            f["id"].fail(f"duplicate landmark id {lid} (also {seen[lid]})")
        seen[lid] = item.path
        name = f["name"].string(max_len=200) if "name" in f else f"L{lid}"
        mean = f["mean"].array((3,))
        cov, tname, color = _landmark_common(item, f, default_template, templates)
        heading = f.get("heading") if "heading" in f else None
        if heading is not None and templates[tname].kind != "polar_grid":
            heading.fail(f"only applies to polar_grid templates, {tname!r} is "
                         f"{templates[tname].kind}")
        items.append((dict(id=lid, name=name, color=color, mean=mean, covariance=cov,
                           template=tname), heading))
    return items


def _resolve_landmarks(items, templates):
    means = np.array([fields["mean"] for fields, _ in items]).reshape(-1, 3)
    rules = {}
    out = []
    for idx, (fields, hnode) in enumerate(items):
        t = templates[fields["template"]]
        heading_deg = rule = None
        if t.kind == "polar_grid":
            h = _heading(hnode) if hnode is not None else t.heading
            if isinstance(h, str):
                if h not in rules:
                    rules[h] = resolve_headings(means, h)
                heading_deg, rule = float(rules[h][idx]), h
            else:
                heading_deg, rule = float(h), "fixed"
        out.append(LandmarkPrior(heading_deg=heading_deg, heading_rule=rule, **fields))
    return tuple(out)


def _team(node, dim):
    f = node.mapping(optional=("comm_range", "step_length", "robots"))
    comm = f["comm_range"].number(lo=0.0, lo_open=True) if "comm_range" in f else None
    step = f["step_length"].number(lo=0.0, lo_open=True) if "step_length" in f else None
    robots, seen = [], {}
    for item in (f["robots"].sequence() if "robots" in f else []):
        r = item.mapping(required=("id", "start"), optional=("pixel_cov",))
        rid = r["id"].string(pattern=r"[A-Za-z][A-Za-z0-9_]*", max_len=64)
        if rid in seen:
            r["id"].fail(f"duplicate robot id {rid!r} (also {seen[rid]})")
        seen[rid] = item.path
        start = r["start"].array((dim,))
        pcov, pname = _pixel_cov(r["pixel_cov"]) if "pixel_cov" in r else (None, None)
        robots.append(RobotSpec(id=rid, start=start, pixel_cov=pcov, pixel_cov_name=pname))
    return TeamSpec(comm_range=comm, step_length=step, robots=tuple(robots))


def _outlines(node):
    out, seen = [], set()
    for item in node.sequence():
        f = item.mapping(required=("name", "points"), optional=("closed",))
        name = f["name"].string(max_len=200)
        if name in seen:
            f["name"].fail(f"duplicate outline name {name!r}")
        seen.add(name)
        pts = f["points"].array((None, 2))
        if len(pts) < 2:
            f["points"].fail("must have at least 2 points")
        out.append(Outline(name=name, points=pts,
                           closed=f["closed"].boolean() if "closed" in f else True))
    return tuple(out)


def _layout(node, outlines):
    from .layout import LayoutSpec  # noqa: PLC0415
    f = node.mapping(optional=("room", "clearance", "robot_radius"))
    room = None
    if "room" in f:
        room = f["room"].string(max_len=200)
        closed = {o.name for o in outlines if o.closed}
        if room not in closed:
            f["room"].fail(f"no closed outline named {room!r} (closed outlines: {', '.join(sorted(closed)) or 'none'})")
    default = LayoutSpec()
    clearance = f["clearance"].number(lo=0.0) if "clearance" in f else default.clearance
    radius = f["robot_radius"].number(lo=0.0) if "robot_radius" in f else default.robot_radius
    return LayoutSpec(room=room, clearance=float(clearance), robot_radius=float(radius))


def parse_document(root):
    """Validate a whole scenario document; return the keyword fields of ``Scenario``."""
    f = root.mapping(required=_REQUIRED_TOP, optional=_TOP)
    if "format" in f:
        version = f["format"].integer(lo=1)
        if version > FORMAT_VERSION:
            f["format"].fail(f"scenario format {version} is newer than this planner "
                             f"understands ({FORMAT_VERSION})")
    name = f["name"].string(pattern=_NAME_RE, max_len=200)
    description = f["description"].string() if "description" in f else ""
    units = f["units"].string(choices=("m", "baseline")) if "units" in f else "m"
    templates = _templates(f["templates"])
    by_name = {t.name: t for t in templates}
    if "default_template" in f:
        default = f["default_template"].string()
        if default not in by_name:
            f["default_template"].fail(f"unknown template {default!r} "
                                       f"(defined: {', '.join(sorted(by_name))})")
    else:
        default = templates[0].name if len(templates) == 1 else None
    sensor = _sensor(f["sensor"])
    covariance = _covariance(f["covariance"])
    dp = _dp(f["dp"])
    clustering = _clustering(f["clustering"]) if "clustering" in f else ClusteringSpec()
    landmarks = _resolve_landmarks(_landmarks(f["landmarks"], default, by_name), by_name)
    dim = templates[0].dimension
    team = _team(f["team"], dim) if "team" in f else TeamSpec()
    outlines = _outlines(f["outlines"]) if "outlines" in f else ()
    layout = _layout(f["layout"], outlines) if "layout" in f else None
    return dict(name=name, description=description, units=units, landmarks=landmarks,
                templates=templates, sensor=sensor, covariance=covariance, dp=dp,
                clustering=clustering, team=team, outlines=outlines, layout=layout)
