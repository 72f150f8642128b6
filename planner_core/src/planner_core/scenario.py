"""Scenario files: the landmarks, local spaces, sensor and planner parameters of one mission.

A scenario is a YAML (or an equivalent dict) document; :func:`load_scenario` validates it
completely and returns a frozen :class:`Scenario`. Every bad value raises one
:class:`~planner_core.errors.PlannerConfigError` whose ``field`` is the dotted path of the
value (``landmarks[3].covariance``); unknown keys are errors too, so a typo never passes
silently. A name without a path (``vii-lab``) resolves to the shipped file
``planner_core/scenarios/<name>.yaml`` (package data ``planner_core.scenarios``).

Format 1 (all lengths in the scenario's ``units``, all angles in degrees)::

    format: 1                      # optional; newer formats are rejected
    name: vii-lab                  # [a-z0-9][a-z0-9._-]*
    description: free text         # optional
    units: m                       # "m" or "baseline" (the stereo baseline, §VI)
    landmarks:                     # EITHER an explicit list ...
      - id: 0                      # unique integer >= 0
        name: red                  # optional (default "L<id>")
        color: "#d62728"           # optional; "#rrggbb" or a lower-case colour name
        mean: [x, y, z]            # prior mean
        covariance: 0.01           # scalar beta (beta * I) or a 3x3 SPD matrix
        template: section          # optional, default: default_template
        heading: 45                # optional override of a polar-grid template's heading
    landmarks:                     # ... OR a seeded uniform random generator
      generate: {count: 100, rectangle: {x_min: 0, x_max: 3000, y_min: 0, y_max: 1500},
                 height: 0, seed: 7, covariance: 1.0, template: shells, color: gray}
    default_template: shells       # optional if there is a single template
    templates:
      shells: {kind: hemispherical_shells, n_views: 177,
               radii: [20, 24, 28, 32, 36, 40],      # or {start: 20, stop: 40, num: 6}
               seed: 0}
      ring:   {kind: polar_grid, shape: circle,      # section | semicircle | circle
               r_min: 0.3, r_max: 0.5, n_radii: 5, step_deg: 15,
               heading: 0,            # degrees, "face_center" or "away_from_neighbors"
               section_deg: 90,       # shape section only
               camera_height: 0.3}
    sensor:
      camera: {width: 54, height: 43, fov_deg: 60,   # or focal_px (exactly one of the two)
               baseline: 0.12, min_disparity_px: 0.5}
      pixel_cov: P_r2                # "P_r1", "P_r2" (Appendix A) or a 3x3 SPD matrix, px^2
    covariance: {n_l: 10, n_a: 3, n_t: twice_viewing_angles, kappa_l: 10, kappa_a: 7,
                 lambda_max: auto, seed: 0,
                 direction_rule: area, rounding: linear,   # optional, these are the defaults
                 exact_depth: 0}
    dp: {rho: 0.01, gamma: 0.9, tolerance: 1.0e-9,
         objective: paper,             # optional: paper (eq. 3, default) or running
         observe: destination,         # optional: destination (default) or origin (eq. 2)
         allow_stay: true,             # optional: repeated views from one pose
         residual_weight: 0}           # optional, running objective: extra weight of the
                                       #   uncertainty the completing step leaves
    clustering: {max_size: 9,        # bisection until every cluster has < max_size landmarks
                 split: halves,      # or min_clusters (see planner_core.clustering)
                 axis: principal}    # or extent
    team:                            # optional defaults for the team simulator / mission
      comm_range: 1500
      step_length: 5
      robots: [{id: r1, start: [x, y], pixel_cov: P_r1}]
    outlines:                        # optional polylines for figures
      - {name: octagon, closed: true, points: [[x, y], ...]}
    layout:                          # optional (polar grids in metres; these are the defaults)
      room: null                     # name of the closed outline bounding poses and starts
      clearance: 0.25                # every workspace pose and start this far from every landmark
      robot_radius: 0.17             # starts keep 2 robot_radius from starts and poses

Planar scenarios in metres (polar grids) must be drivable: :func:`load_scenario` checks
their layout (:mod:`planner_core.layout`: poses and starts inside the room, clear of every
landmark) and fails naming the offending landmark (``landmarks[3]: workspace pose ...``).

Headings of polar grids (the direction of the middle of a section / semicircle, degrees
from world x): a number, ``face_center`` (towards the centroid of all landmark means, in
the plane; 0 for a landmark at the centroid) or ``away_from_neighbors`` (along
``sum_j (x_i - x_j) / |x_i - x_j|^2`` over the other landmarks, in the plane; 0 if that
vanishes). A landmark's ``heading`` key overrides its template's.

``n_t: twice_viewing_angles`` is §VII's "twice the number of viewing angles in the local
workspaces": it is resolved per local space by the bundle builder as twice the number of
distinct bearings (directions from the landmark to the poses) of that space.
``lambda_max: auto`` is eq. 4: ``max(max_p tr Q(x_hat, p), lambda_max(Sigma_0))``.

Polar-grid templates plan in the plane (d = 2, n = 2, planar block of Q); shells in 3-D.
All templates of a scenario must have the same dimension (one cluster DP mixes them).
"""
import importlib.resources
import pathlib
import re
from dataclasses import dataclass, field

import numpy as np
import yaml

from .errors import PlannerConfigError
from .schema import Node, check_json_safe
from .stereo import P_R1, P_R2, StereoCamera

__all__ = ["Scenario", "LandmarkPrior", "ShellsTemplate", "PolarGridTemplate", "SensorSpec",
           "CovarianceSpec", "DPSpec", "ClusteringSpec", "RobotSpec", "TeamSpec", "Outline",
           "load_scenario", "shipped_scenarios", "resolve_scenario_path", "FORMAT_VERSION"]

#: Scenario format version written / understood by this module.
FORMAT_VERSION = 1
NAMED_PIXEL_COVS = {"P_r1": P_R1, "P_r2": P_R2}
HEADING_RULES = ("face_center", "away_from_neighbors")
TWICE_VIEWING_ANGLES = "twice_viewing_angles"
_NAME_RE = r"[a-z0-9][a-z0-9._-]*"
_TEMPLATE_RE = r"[A-Za-z0-9_][A-Za-z0-9_.-]*"
_COLOR_RE = r"#[0-9a-fA-F]{6}|[a-z][a-z ]*"


def _ro(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class LandmarkPrior:
    """Prior ``N(mean, covariance)`` of one landmark and the local space it uses.

    Attributes
    ----------
    id : int
        Global landmark id (unique, >= 0).
    name, color : str
    mean : ndarray, shape ``(3,)``
        Prior mean, scenario length unit.
    covariance : ndarray, shape ``(3, 3)``
        Prior covariance ``Sigma_0`` (SPD), length unit squared.
    template : str
        Name of the local pose-space template.
    heading_deg : float or None
        Resolved heading of a polar-grid space (degrees in [0, 360)), None for shells.
    heading_rule : str or None
        How it was obtained: ``"fixed"``, ``"face_center"`` or ``"away_from_neighbors"``.
    """

    id: int
    name: str
    color: str
    mean: np.ndarray
    covariance: np.ndarray
    template: str
    heading_deg: float = None
    heading_rule: str = None


@dataclass(frozen=True)
class ShellsTemplate:
    """§VI-A pose space: ``n_views`` views on upper hemispherical shells of ``radii``."""

    name: str
    n_views: int
    radii: tuple
    seed: int = 0
    kind: str = "hemispherical_shells"
    dimension: int = 3


@dataclass(frozen=True)
class PolarGridTemplate:
    """§VII planar pose space: polar grid ``shape`` in {section, semicircle, circle}.

    ``heading`` is a number of degrees or a rule (see the module docstring).
    """

    name: str
    shape: str
    r_min: float
    r_max: float
    n_radii: int
    step_deg: float
    heading: object = 0.0
    section_deg: float = 90.0
    camera_height: float = 0.0
    kind: str = "polar_grid"
    dimension: int = 2


@dataclass(frozen=True, eq=False)
class SensorSpec:
    """The planning stereo rig and pixel covariance.

    Attributes
    ----------
    width, height : int
        Image size, px.
    focal_px : float
        Focal length, px (from ``fov_deg`` if that was given: ``(width/2) / tan(fov/2)``).
    fov_deg : float or None
        Horizontal field of view when given, degrees.
    baseline : float
        Stereo baseline, scenario length unit.
    min_disparity_px : float
    pixel_cov : ndarray, shape ``(3, 3)``
        Pixel covariance ``P``, px^2.
    pixel_cov_name : str
        ``"P_r1"``, ``"P_r2"`` or ``"explicit"``.
    """

    width: int
    height: int
    focal_px: float
    fov_deg: float
    baseline: float
    min_disparity_px: float
    pixel_cov: np.ndarray
    pixel_cov_name: str

    def camera(self):
        """The :class:`~planner_core.stereo.StereoCamera` of this sensor."""
        return StereoCamera(width=self.width, height=self.height, focal_px=self.focal_px,
                            baseline=self.baseline, min_disparity_px=self.min_disparity_px)


@dataclass(frozen=True)
class CovarianceSpec:
    """Covariance-space parameters (§III-A); ``n_t`` may be ``"twice_viewing_angles"``
    and ``lambda_max`` may be ``"auto"`` (eq. 4). ``direction_rule`` (``"area"`` /
    ``"uniform"``), ``rounding`` (``"linear"`` / ``"log"`` / ``"cover"``) and
    ``exact_depth`` (0-2): see :class:`planner_core.covariance_space.CovarianceSpaceConfig`
    (optional keys, defaults = the paper's rules)."""

    n_l: int
    n_a: int
    n_t: object
    kappa_l: float
    kappa_a: float
    lambda_max: object
    seed: int = 0
    direction_rule: str = "area"
    rounding: str = "linear"
    exact_depth: int = 0


@dataclass(frozen=True)
class DPSpec:
    """Trade-off ``rho`` in [0, 1], discount ``gamma`` in (0, 1), VI tolerance (> 0), and
    the information term of the local reward, ``objective``: ``"paper"`` (eq. 3, default) or
    ``"running"``; ``observe``: ``"destination"`` (default) or ``"origin"`` (eq. 2's timing);
    ``allow_stay``: whether a repeated view from the same pose is an action (default True);
    ``residual_weight``: ``κ >= 0``, the running objective's extra weight on the uncertainty
    the completing step leaves (default 0); see :mod:`planner_core.local_dp`."""

    rho: float
    gamma: float
    tolerance: float = 1e-9
    objective: str = "paper"
    observe: str = "destination"
    allow_stay: bool = True
    residual_weight: float = 0.0


@dataclass(frozen=True)
class ClusteringSpec:
    """Recursive bisection until every cluster has fewer than ``max_size`` landmarks.

    ``split`` and ``axis`` are passed to :func:`planner_core.clustering.bisect_clusters`
    (``"halves"``: cut at the median, the paper's rule; ``"min_clusters"``: uneven cuts
    giving the fewest clusters; ``"principal"`` / ``"extent"``: the cut direction).
    """

    max_size: int = 9
    split: str = "halves"
    axis: str = "principal"


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """A team member: id, start position ``(d,)`` and its own pixel covariance (optional)."""

    id: str
    start: np.ndarray
    pixel_cov: np.ndarray = None
    pixel_cov_name: str = None


@dataclass(frozen=True)
class TeamSpec:
    """Team defaults: communication range ``comm_range`` (Delta), step length (delta l),
    robots; ``None`` where the scenario gives none."""

    comm_range: float = None
    step_length: float = None
    robots: tuple = ()


@dataclass(frozen=True, eq=False)
class Outline:
    """A named polyline ``points (K, 2)`` for figures (closed polygon if ``closed``)."""

    name: str
    points: np.ndarray
    closed: bool = True


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario (see the module docstring for the file format).

    Attributes
    ----------
    name, description, units : str
    landmarks : tuple of LandmarkPrior
        In file order (generated: by id).
    templates : tuple of ShellsTemplate / PolarGridTemplate
    sensor : SensorSpec
    covariance : CovarianceSpec
    dp : DPSpec
    clustering : ClusteringSpec
    team : TeamSpec
    outlines : tuple of Outline
    layout : LayoutSpec or None
        The ``layout`` section (None: the defaults of :mod:`planner_core.layout`).
    document : dict
        The input document (plain JSON data), echoed into bundles.
    source : str
        File it was read from, or ``"<dict>"``.
    """

    name: str
    description: str
    units: str
    landmarks: tuple
    templates: tuple
    sensor: SensorSpec
    covariance: CovarianceSpec
    dp: DPSpec
    clustering: ClusteringSpec
    team: TeamSpec
    outlines: tuple = ()
    layout: object = None
    document: dict = field(default_factory=dict)
    source: str = "<dict>"

    @property
    def dimension(self):
        """Dimension d of the robot positions (2 for polar grids, 3 for shells)."""
        return self.templates[0].dimension

    def template(self, name):
        """The template called ``name``."""
        for t in self.templates:
            if t.name == name:
                return t
        raise KeyError(name)

    @property
    def landmark_ids(self):
        """ndarray of int, shape ``(M,)``."""
        return np.array([lm.id for lm in self.landmarks], dtype=np.int64)

    @property
    def means(self):
        """Prior means, ndarray shape ``(M, 3)``."""
        return np.array([lm.mean for lm in self.landmarks], dtype=float).reshape(-1, 3)

    @property
    def covariances(self):
        """Prior covariances, ndarray shape ``(M, 3, 3)``."""
        return np.array([lm.covariance for lm in self.landmarks], dtype=float).reshape(-1, 3, 3)


# --------------------------------------------------------------------------- YAML


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that rejects duplicate keys and reads ``1e-2`` as a float."""


def _construct_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise PlannerConfigError(f"line {key_node.start_mark.line + 1}",
                                     f"unhashable mapping key {key!r}") from None
        if key in seen:
            raise PlannerConfigError(f"line {key_node.start_mark.line + 1}",
                                     f"duplicate key {key!r} (first at line {seen[key]})")
        seen[key] = key_node.start_mark.line + 1
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+][0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def parse_yaml(text, source="<string>"):
    """Parse scenario YAML text into plain data (PlannerConfigError on syntax errors)."""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise PlannerConfigError("<yaml>", f"invalid YAML in {source}: {exc}") from None


# --------------------------------------------------------------------------- names


def shipped_scenarios():
    """Names of the scenarios shipped in ``planner_core.scenarios`` (sorted)."""
    root = importlib.resources.files("planner_core.scenarios")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def resolve_scenario_path(name_or_path):
    """Path of a scenario given as a file path or a shipped scenario name.

    Raises
    ------
    PlannerConfigError
        ``field = "scenario"`` if it is neither an existing file nor a shipped name.
    """
    text = str(name_or_path)
    path = pathlib.Path(text)
    if path.is_file():
        return path
    stem = text[:-5] if text.endswith(".yaml") else text
    if "/" not in text and re.fullmatch(_NAME_RE, stem):
        res = importlib.resources.files("planner_core.scenarios") / f"{stem}.yaml"
        if res.is_file():
            return pathlib.Path(str(res))
    raise PlannerConfigError("scenario", f"{text!r} is neither a file nor a shipped scenario "
                                         f"(shipped: {', '.join(shipped_scenarios())})")


def load_scenario(source):
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, os.PathLike or dict
        A YAML file, a shipped scenario name (``"vii-lab"``) or an already parsed document.

    Returns
    -------
    Scenario

    Raises
    ------
    PlannerConfigError
        At the first invalid value, with its dotted field name.
    """
    if isinstance(source, dict):
        doc, origin = source, "<dict>"
    else:
        path = resolve_scenario_path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise PlannerConfigError("scenario", f"cannot read {path}: {exc}") from None
        doc, origin = parse_yaml(text, str(path)), str(path)
    from .scenario_parse import parse_document  # noqa: PLC0415 (keeps this module small)
    fields = parse_document(Node(doc, "", PlannerConfigError))
    check_json_safe(doc, "", PlannerConfigError)
    scenario = Scenario(document=_plain(doc), source=origin, **fields)
    from .layout import check_layout  # noqa: PLC0415
    check_layout(scenario)
    return scenario


def _plain(value):
    """Deep copy of plain JSON-like data."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def resolve_headings(means, rule):
    """Headings (degrees in [0, 360)) of a heading ``rule`` for every landmark.

    Parameters
    ----------
    means : ndarray, shape ``(M, 3)``
    rule : {"face_center", "away_from_neighbors"}

    Returns
    -------
    ndarray, shape ``(M,)``
    """
    xy = np.asarray(means, dtype=float)[:, :2]
    if rule == "face_center":
        vec = xy.mean(axis=0) - xy
    elif rule == "away_from_neighbors":
        diff = xy[:, None, :] - xy[None, :, :]
        d2 = np.sum(diff * diff, axis=-1)
        np.fill_diagonal(d2, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(d2 > 0, 1.0 / d2, 0.0)
        vec = np.sum(diff * w[..., None], axis=1)
    else:
        raise ValueError(rule)
    norm = np.linalg.norm(vec, axis=1)
    scale = max(float(np.max(np.ptp(xy, axis=0))) if len(xy) > 1 else 1.0, 1e-300)
    tiny = 1e-9 * scale if rule == "face_center" else 1e-9 / scale
    out = np.degrees(np.arctan2(vec[:, 1], vec[:, 0])) % 360.0
    out[norm <= tiny] = 0.0
    return out
