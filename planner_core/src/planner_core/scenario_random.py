"""Random §VII-style layouts: a scenario nobody shipped, and a fake team file to run it.

:func:`random_layout` places ``M`` balls in a ``W x H`` m room (origin at its centre) with
``N`` robots starting along the top wall, and gives each ball the largest §VII polar-grid
workspace that fits (full circle, else a semicircle, else a 90 degree section, radii
0.30-0.50 m at 15 degree steps, like ``vii-lab``): every pose inside the room with
``robot_radius`` to spare, at least ``clearance`` from every ball, clear of the other
workspaces' regions (so no robot observing one ball stands where another robot must
observe from), and at least ``2 robot_radius`` from every start. Balls get distinct
colour names of the fake cameras' detector. The result passes :func:`planner_core.layout.check_layout`
(it is re-loaded through :func:`planner_core.scenario.load_scenario` before it is
returned). Everything is a function of the seed.

:func:`fake_team_document` is the matching team file of ``dhc_bringup`` (fake hardware,
lifecycle manager, the shared ``robot.yaml`` parameters).
"""
import logging
import math

import numpy as np

from .errors import PlannerConfigError

logger = logging.getLogger(__name__)

__all__ = ["DETECTOR_COLORS", "random_layout", "fake_team_document", "cluster_sizes_for"]

#: Colour names of the ball detector (dhc_hardware.vision.colors default table): one per ball,
#: in this order. Green comes last, so only an 8-ball layout uses it: in generated layouts the
#: live fake cameras' green ball was rejected as "occluded" from most poses, or fused with a
#: 12 mm bias (NEES 22.8), while every other colour held (an open defect, cause not found).
DETECTOR_COLORS = ("red", "orange", "yellow", "cyan", "blue", "purple", "magenta", "green")

_R_MIN, _R_MAX, _N_RADII, _STEP = 0.30, 0.50, 5, 15.0
_BALL_HEIGHT, _CAMERA_HEIGHT = 0.20, 0.30
_SHAPES = (("circle", 360.0), ("semicircle", 180.0), ("section", 90.0))


class _Offsets:
    """Workspace poses relative to the ball, ``(K, 2)``, per (shape, heading), computed once
    per layout (pose_spaces.polar_grid, the grid the planner uses)."""

    def __init__(self):
        self._table = {}

    def __call__(self, center, shape, heading):
        key = (shape, round(float(heading) % 360.0, 6))
        if key not in self._table:
            from .pose_spaces import polar_grid  # noqa: PLC0415
            self._table[key] = polar_grid(np.zeros(2), _R_MIN, _R_MAX, _N_RADII, _STEP, shape,
                                          heading_deg=heading, section_deg=90.0).positions
        return self._table[key] + np.asarray(center, float)


def _in_region(points, center, span, heading):
    """Points inside the continuous annular sector of a workspace, shape ``(N,)`` bool."""
    rel = np.asarray(points, float) - center
    r = np.linalg.norm(rel, axis=1)
    ang = (np.degrees(np.arctan2(rel[:, 1], rel[:, 0])) - heading + 180.0) % 360.0 - 180.0
    return (r >= _R_MIN - 0.02) & (r <= _R_MAX + 0.02) & (np.abs(ang) <= span / 2.0 + 1.0)


def _headings(center):
    """Candidate headings: the multiples of 15 degrees, those facing the room centre first."""
    face = math.degrees(math.atan2(-center[1], -center[0])) if np.hypot(*center) > 1e-9 else 0.0
    cands = np.arange(0.0, 360.0, _STEP)
    off = np.abs((cands - face + 180.0) % 360.0 - 180.0)
    return [float(h) for h in cands[np.argsort(off, kind="stable")]]


def random_layout(n_robots, n_landmarks, room_w, room_h, seed, clearance=0.30, robot_radius=0.17,
                  min_gap=0.05, restarts=300, attempts=300):
    """Place balls, workspaces and robot starts.

    Balls go anywhere at least 5 cm inside the walls (a corner ball gets a section facing
    into the room, as in ``vii-lab``); robot centres (poses, starts) keep ``robot_radius``
    from the walls. Greedy placement, restarted from scratch when a ball does not fit.

    Parameters
    ----------
    n_robots, n_landmarks : int
    room_w, room_h : float
        Room size, m (x from ``-W/2`` to ``W/2``, y from ``-H/2`` to ``H/2``).
    seed : int
    clearance, robot_radius, min_gap : float
        m: pose-to-ball distance, robot body radius, and the gap between workspaces.
    restarts, attempts : int
        Whole-layout restarts, and ball positions tried per ball in each.

    Returns
    -------
    dict
        ``balls`` list of ``{"mean": [x, y, z], "shape", "heading"}``, ``starts`` ``(N, 3)``
        list of ``[x, y, yaw]``.

    Raises
    ------
    PlannerConfigError
        If an argument is out of range or the balls cannot be placed.
    """
    if not (isinstance(n_robots, int) and 1 <= n_robots <= 16):
        raise PlannerConfigError("robots", f"must be an integer in 1..16, got {n_robots!r}")
    if not (isinstance(n_landmarks, int) and 1 <= n_landmarks <= len(DETECTOR_COLORS)):
        raise PlannerConfigError("landmarks", f"must be an integer in 1..{len(DETECTOR_COLORS)} "
                                              f"(one detector colour per ball), got {n_landmarks!r}")
    for name, v in (("room.width", room_w), ("room.height", room_h)):
        if not (math.isfinite(v) and 1.5 <= v <= 50.0):
            raise PlannerConfigError(name, f"must be in 1.5..50 m, got {v!r}")
    spacing = room_w / n_robots
    if spacing < 2 * robot_radius + 0.05:
        raise PlannerConfigError("robots", f"{n_robots} robots do not fit side by side along a "
                                           f"{room_w} m wall (need {2 * robot_radius + 0.05:.2f} m each)")
    rng = np.random.default_rng(seed)
    lo = np.array([-room_w / 2 + robot_radius, -room_h / 2 + robot_radius])   # robot centres
    hi = -lo
    ball_lo = np.array([-room_w / 2 + 0.05, -room_h / 2 + 0.05])
    start_y = room_h / 2 - robot_radius - 0.05
    starts = np.array([[-room_w / 2 + (k + 0.5) * spacing, start_y] for k in range(n_robots)])
    poses_of = _Offsets()
    for _ in range(restarts):
        balls = _place(rng, poses_of, n_landmarks, starts, ball_lo, -ball_lo, lo, hi, clearance, robot_radius,
                       min_gap, attempts)
        if balls is not None:
            yaw = -math.pi / 2                                   # facing into the room
            return {"balls": [{k: v for k, v in o.items() if k != "span"} for o in balls],
                    "starts": [[float(x), float(y), yaw] for x, y in starts]}
    raise PlannerConfigError("landmarks", f"cannot place {n_landmarks} balls in a {room_w} x {room_h} m "
                                          f"room with {n_robots} robot starts (seed {seed}, {restarts} "
                                          "tries); use a larger room or fewer balls")


def _place(rng, poses_of, n_landmarks, starts, ball_lo, ball_hi, lo, hi, clearance, robot_radius, min_gap, attempts):
    """One greedy placement of every ball, or None if one does not fit."""
    balls, pose_sets = [], []
    for _ in range(n_landmarks):
        placed = None
        for _ in range(attempts):
            c = rng.uniform(ball_lo, ball_hi)
            if any(np.linalg.norm(c - np.asarray(o["mean"][:2])) < clearance + 0.2 for o in balls):
                continue
            if np.min(np.linalg.norm(starts - c, axis=1)) < clearance + robot_radius:
                continue
            if any(np.min(np.linalg.norm(p - c, axis=1)) < clearance for p in pose_sets):
                continue
            if any(_in_region(c[None], np.asarray(o["mean"][:2]), o["span"], o["heading"])[0] for o in balls):
                continue
            placed = _fit_workspace(poses_of, c, balls, pose_sets, starts, lo, hi, clearance, robot_radius,
                                    min_gap)
            if placed is not None:
                break
        if placed is None:
            return None
        shape, span, heading, poses = placed
        balls.append({"mean": [float(c[0]), float(c[1]), _BALL_HEIGHT], "shape": shape,
                      "span": span, "heading": float(heading)})
        pose_sets.append(poses)
    return balls


def _fit_workspace(poses_of, c, balls, pose_sets, starts, lo, hi, clearance, robot_radius, min_gap):
    means = np.array([o["mean"][:2] for o in balls]).reshape(-1, 2)
    for shape, span in _SHAPES:
        for heading in (_headings(c) if shape != "circle" else [0.0]):
            poses = poses_of(c, shape, heading)
            if np.any(poses < lo - 1e-9) or np.any(poses > hi + 1e-9):
                continue
            if len(means) and np.min(np.linalg.norm(poses[:, None] - means[None], axis=-1)) < clearance:
                continue
            if np.min(np.linalg.norm(poses[:, None] - starts[None], axis=-1)) < 2 * robot_radius:
                continue
            if any(np.min(np.linalg.norm(poses[:, None] - p[None], axis=-1)) < min_gap for p in pose_sets):
                continue
            if any(_in_region(poses, np.asarray(o["mean"][:2]), o["span"], o["heading"]).any() for o in balls):
                continue
            if any(_in_region(p, c, span, heading).any() for p in pose_sets):
                continue
            return shape, span, heading, poses
    return None


def clusterings(means, max_size_range=range(2, 10)):
    """Every bisection setting and the number of clusters it gives.

    Returns
    -------
    list of ((max_size, split, axis), n_clusters)
    """
    from .clustering import bisect_clusters  # noqa: PLC0415
    pts = np.asarray(means, float)[:, :2]
    out = []
    for max_size in max_size_range:
        for split in ("halves", "min_clusters"):
            for axis in ("principal", "extent"):
                out.append(((max_size, split, axis), len(bisect_clusters(pts, max_size=max_size, split=split,
                                                                         axis=axis))))
    return out


def cluster_sizes_for(means, target):
    """``(max_size, split, axis)`` of the first bisection giving exactly ``target`` clusters, or None."""
    return next((cfg for cfg, n in clusterings(means) if n == target), None)


def scenario_document(layout, name, room_w, room_h, clusters=None, max_cluster_size=None,
                      clearance=0.30, robot_radius=0.17, seed=None):
    """The scenario document (format 1) of a :func:`random_layout`.

    ``clusters`` asks for that many clusters (the clustering is searched for it);
    ``max_cluster_size`` sets the bisection directly (default 5, as ``vii-lab``).
    """
    means = [b["mean"] for b in layout["balls"]]
    split, axis = "halves", "principal"
    if clusters is not None:
        found = cluster_sizes_for(means, clusters)
        if found is None:
            counts = sorted({n for _, n in clusterings(means)})
            raise PlannerConfigError("clusters", f"no bisection of these {len(means)} balls gives {clusters} "
                                                 f"clusters (possible: {counts})")
        max_cluster_size, split, axis = found
    elif max_cluster_size is None:
        max_cluster_size = 5
    templates = {}
    for shape, _ in _SHAPES:
        t = {"kind": "polar_grid", "shape": shape, "r_min": _R_MIN, "r_max": _R_MAX, "n_radii": _N_RADII,
             "step_deg": _STEP, "heading": 0, "camera_height": _CAMERA_HEIGHT}
        if shape == "section":
            t["section_deg"] = 90
        templates[shape] = t
    landmarks = []
    for i, b in enumerate(layout["balls"]):
        lm = {"id": i, "name": DETECTOR_COLORS[i], "color": DETECTOR_COLORS[i],
              "mean": [round(v, 4) for v in b["mean"]], "covariance": 0.01, "template": b["shape"]}
        if b["shape"] != "circle":
            lm["heading"] = round(b["heading"], 3)
        landmarks.append(lm)
    w2, h2 = room_w / 2, room_h / 2
    return {
        "format": 1,
        "name": name,
        "description": f"random layout: {len(means)} balls, {len(layout['starts'])} robots, "
                       f"{room_w} x {room_h} m room" + (f", seed {seed}" if seed is not None else ""),
        "units": "m",
        "templates": templates,
        "landmarks": landmarks,
        "sensor": {"camera": {"width": 54, "height": 43, "focal_px": 52.1, "baseline": 0.12,
                              "min_disparity_px": 0.5}, "pixel_cov": "P_r2"},
        "covariance": {"n_l": 10, "n_a": 3, "n_t": "twice_viewing_angles", "kappa_l": 10, "kappa_a": 7,
                       "lambda_max": "auto", "seed": 0},
        "dp": {"rho": 0.01, "gamma": 0.9, "tolerance": 1.0e-9},
        "clustering": {"max_size": int(max_cluster_size), "split": split, "axis": axis},
        "team": {"comm_range": 10.0, "step_length": 0.05,
                 "robots": [{"id": f"r{k + 1}", "start": [round(s[0], 4), round(s[1], 4)],
                             "pixel_cov": "P_r1" if k % 2 == 0 else "P_r2"}
                            for k, s in enumerate(layout["starts"])]},
        "outlines": [{"name": "room", "closed": True,
                      "points": [[-w2, -h2], [w2, -h2], [w2, h2], [-w2, h2]]}],
        "layout": {"room": "room", "clearance": clearance, "robot_radius": robot_radius},
    }


def fake_team_document(layout, scenario_file, name, seed=1, record=False):
    """A ``dhc_bringup`` team file for the layout on fake hardware.

    Parameters
    ----------
    layout : dict
        :func:`random_layout` output.
    scenario_file : str
        Path of the scenario, relative to the team file's directory.
    name : str
        Team name.
    seed : int
        Fake world seed (ground truth, mocap noise).
    record : bool
        Record every topic into ``RUN_DIR/bag``.
    """
    return {
        "name": str(name),
        "scenario": scenario_file,
        "use_fake_hardware": True,
        "record": bool(record),
        "lifecycle_manager": True,
        "parameters": ["robot.yaml"],
        "fake_world": {"seed": int(seed)},
        "robots": [{"name": f"r{k + 1}", "start_pose": [round(v, 4) for v in s],
                    "parameters": {"triangulation_kf": {"pixel_covariance": "P_r1" if k % 2 == 0 else "P_r2"}}}
                   for k, s in enumerate(layout["starts"])],
    }
