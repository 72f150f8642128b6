"""The robot's LandmarkEstimator, built from its ``triangulation_kf`` parameters without ROS.

``dhc-replay`` must fuse exactly as the robot did, so this module builds the
:class:`dhc_triangulation.estimator.LandmarkEstimator` the way
``TriangulationKf.__init__`` does (same calibration, rectified camera, bias model,
measurement pipeline, rig mount, range limit and gate), from

1. the node's parameter defaults, read from the ``PARAMETERS`` table in the node's
   source file (parsed, not imported: importing the node needs rclpy),
2. the run's parameter file ``RUN_DIR/params/<robot>__triangulation_kf.yaml`` that
   ``dhc_launch`` / ``dhc-mission`` wrote for the node (``--params-file`` format),
3. explicit overrides (``dhc-replay -p name=value``).

The landmark priors come from the policy bundle (``planner_core.bundle.load_bundle``)
or, without a bundle, from a recorded ``landmarks/estimates`` message published before
the first observation (every filter still at its prior: ``n_observations == 0``; the
node publishes one per second from its start), which carries the priors bit for bit.
"""
import ast
import dataclasses
import importlib.util
import logging
import pathlib

import numpy as np
import yaml
from dhc_hardware.errors import HardwareConfigError

logger = logging.getLogger(__name__)

NODE_NAME = "triangulation_kf"
NODE_MODULE = "dhc_triangulation.triangulation_kf_node"


def node_parameter_defaults(module=NODE_MODULE):
    """``{name: default}`` of the node's ``PARAMETERS`` table, read from its source.

    Raises
    ------
    HardwareConfigError
        If the module or a literal ``PARAMETERS = {...}`` table is not found.
    """
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.origin:
        raise HardwareConfigError(f"{module}: not installed (is ros2_ws built and sourced?)")
    tree = ast.parse(pathlib.Path(spec.origin).read_text(), spec.origin)
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "PARAMETERS"
                                                for t in node.targets):
            try:
                table = ast.literal_eval(node.value)
            except ValueError:
                break
            return {name: value[0] for name, value in table.items()}
    raise HardwareConfigError(f"{spec.origin}: no literal PARAMETERS table")


def load_params_file(path, node=NODE_NAME):
    """The parameters of ``node`` in a ROS 2 ``--params-file`` YAML.

    Accepts ``{"/r1/triangulation_kf": {"ros__parameters": {...}}}`` (what the launcher
    writes), a ``/**`` wildcard entry, or a dhc parameter file ``{node: {...}}``.

    Raises
    ------
    HardwareConfigError
        Unreadable file or no entry for ``node``.
    """
    path = pathlib.Path(path)
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise HardwareConfigError(f"params file {path}: {exc}") from None
    if not isinstance(doc, dict):
        raise HardwareConfigError(f"params file {path}: not a mapping")
    for key, value in doc.items():
        name = str(key).rstrip("/").rsplit("/", 1)[-1]
        if name in (node, "**") and isinstance(value, dict):
            params = value.get("ros__parameters", value if name == node else None)
            if isinstance(params, dict):
                return dict(params)
    raise HardwareConfigError(f"params file {path}: no parameters of node {node!r}")


#: triangulation_kf parameters that name files or directories (relative: to the run directory).
PATH_PARAMETERS = ("bundle_path", "bias_file", "calibration_dir")


def run_dirs_of(bag_path):
    """Candidate run directories of a bag: the bag directory's parent, then the bag directory."""
    bag = pathlib.Path(bag_path).resolve()
    bag_dir = bag if bag.is_dir() else bag.parent
    return [bag_dir.parent, bag_dir]


def run_params_file(bag_path, robot, run_dir=None):
    """``RUN_DIR/params/<robot>__triangulation_kf.yaml`` (of ``run_dir``, else next to a bag), or None."""
    dirs = [pathlib.Path(run_dir).resolve()] if run_dir is not None else run_dirs_of(bag_path)
    for d in dirs:
        candidate = d / "params" / f"{robot}__{NODE_NAME}.yaml"
        if candidate.is_file():
            return candidate
    return None


def params_candidates(bag_path, run_dir=None):
    """Every ``*__triangulation_kf.yaml`` of the run directories (for error messages)."""
    dirs = [pathlib.Path(run_dir).resolve()] if run_dir is not None else run_dirs_of(bag_path)
    out = []
    for d in dirs:
        out += sorted((d / "params").glob(f"*__{NODE_NAME}.yaml")) if (d / "params").is_dir() else []
    return out


def run_dir_of_params(path):
    """The run directory of a params file: the parent of its ``params/`` directory, else its directory."""
    path = pathlib.Path(path).resolve()
    return path.parent.parent if path.parent.name == "params" else path.parent


def resolve_paths(params, run_dir):
    """Resolve the path parameters of ``params`` (in place) against ``run_dir``.

    A relative path is taken relative to the run directory (what the launcher writes). An
    absolute path that does not exist is looked for inside ``run_dir`` by its trailing
    components (a run directory that was moved); the rebased path is used and reported.

    Returns
    -------
    list of str
        Warnings (rebased or missing paths).
    """
    warnings = []
    run_dir = pathlib.Path(run_dir)
    for name in PATH_PARAMETERS:
        value = params.get(name)
        if not value:
            continue
        path = pathlib.Path(str(value))
        if not path.is_absolute():
            params[name] = str(run_dir / path)
            continue
        if path.exists():
            continue
        parts = path.parts[1:]
        for k in range(len(parts)):
            candidate = run_dir.joinpath(*parts[k:])
            if candidate.exists():
                params[name] = str(candidate)
                warnings.append(f"{name}: {path} does not exist; using {candidate} (the run directory was moved?)")
                break
        else:
            if name != "bundle_path":        # priors then come from the bag; the result says so
                warnings.append(f"{name}: {path} does not exist (and nothing of that name is in {run_dir})")
    return warnings


@dataclasses.dataclass(frozen=True)
class LandmarkPriors:
    """The filters' initial state: ids, colours, means ``(M, 3)`` m, covariances ``(M, 3, 3)`` m^2."""

    ids: tuple
    colors: tuple
    means: np.ndarray
    covariances: np.ndarray
    source: str

    def __post_init__(self):
        m = len(self.ids)
        if m == 0:
            raise HardwareConfigError("priors: no landmarks")
        if np.shape(self.means) != (m, 3) or np.shape(self.covariances) != (m, 3, 3) or len(self.colors) != m:
            raise HardwareConfigError(f"priors ({self.source}): expected {m} colours, means (M, 3) and "
                                      f"covariances (M, 3, 3)")
        if not (np.all(np.isfinite(self.means)) and np.all(np.isfinite(self.covariances))):
            raise HardwareConfigError(f"priors ({self.source}): not finite")


def priors_from_bundle(path):
    """Priors of a policy bundle (``planner_core.bundle.load_bundle(path).landmarks``).

    Raises
    ------
    planner_core.errors.BundleError
        A malformed bundle.
    HardwareConfigError
        If planner_core has no bundle loader.
    """
    try:
        from planner_core.bundle import load_bundle
    except ImportError as exc:
        raise HardwareConfigError(f"bundle: planner_core.bundle is not available ({exc})") from None
    lm = load_bundle(path).landmarks
    return LandmarkPriors(tuple(int(i) for i in lm.ids), tuple(str(c) for c in lm.colors),
                          np.asarray(lm.means, float).reshape(-1, 3),
                          np.asarray(lm.covariances, float).reshape(-1, 3, 3), f"bundle {path}")


def priors_from_estimates(msg, where="bag"):
    """Priors from a decoded LandmarkEstimateArray whose filters have no observation yet.

    Returns
    -------
    LandmarkPriors or None
        None if the message is empty or any landmark already has observations.
    """
    if not len(msg.estimates) or any(int(e.n_observations) != 0 for e in msg.estimates):
        return None
    est = sorted(msg.estimates, key=lambda e: int(e.landmark_id))
    return LandmarkPriors(tuple(int(e.landmark_id) for e in est), tuple(str(e.color) for e in est),
                          np.array([[e.position.x, e.position.y, e.position.z] for e in est], dtype=float),
                          np.array([np.asarray(e.covariance, float).reshape(3, 3) for e in est]),
                          f"prior-only landmarks/estimates message in the {where}")


# The estimator is built by the same function the node uses (no mirror to keep in sync).
from dhc_triangulation.estimator import EstimatorSetup, build_estimator  # noqa: E402,F401


@dataclasses.dataclass
class ResolvedParams:
    """Parameters of a replay and where they came from."""

    params: dict
    source: str
    path: object = None               # the params file read, or None (node defaults)
    warnings: list = dataclasses.field(default_factory=list)


def resolve_run_params(bag_path, robot, params_file=None, overrides=None, run_dir=None):
    """Node defaults <- params file <- ``overrides``, with path parameters resolved.

    The params file is ``params_file``, else ``RUN_DIR/params/<robot>__triangulation_kf.yaml``
    of ``run_dir`` (or of the run directory the bag is in). Without one, the node defaults
    are used and a warning names where it was looked for and which robots' files exist.

    Returns
    -------
    ResolvedParams

    Raises
    ------
    HardwareConfigError
        Unreadable params file, or an override that is not a parameter of the node.
    """
    params = node_parameter_defaults()
    source = "node defaults"
    warnings = []
    path = pathlib.Path(params_file) if params_file else run_params_file(bag_path, robot, run_dir)
    if path is not None:
        params.update(load_params_file(path))
        source = str(path)
        warnings += resolve_paths(params, run_dir if run_dir is not None and not params_file
                                  else run_dir_of_params(path))
    else:
        where = ([str(pathlib.Path(run_dir).resolve() / "params")] if run_dir is not None
                 else [str(d / "params") for d in run_dirs_of(bag_path)])
        others = [c.name.split("__")[0] for c in params_candidates(bag_path, run_dir)]
        warnings.append(f"no params file {robot}__{NODE_NAME}.yaml for robot {robot!r} (looked in "
                        f"{', '.join(where)}): the node's default parameters are used"
                        + (f"; the run has params of {others} (choose with --robot, or give --params)"
                           if others else "; give --params or --run-dir"))
    if overrides:
        unknown = set(overrides) - set(params)
        if unknown:
            raise HardwareConfigError(f"-p {sorted(unknown)[0]}: not a triangulation_kf parameter")
        params.update(overrides)
        source += " + command-line overrides"
    if not params.get("robot_id") or (path is None and "robot_id" not in (overrides or {})):
        params["robot_id"] = robot
    return ResolvedParams(params, source, path, warnings)


def resolve_params(bag_path, robot, params_file=None, overrides=None):
    """Node defaults <- run params file (or ``params_file``) <- ``overrides``.

    Returns
    -------
    (dict, str)
        Parameters and a description of where they came from (see :func:`resolve_run_params`).
    """
    res = resolve_run_params(bag_path, robot, params_file, overrides)
    return res.params, res.source


def calibration_from_camera_info(left, right, source):
    """StereoCalibration of two decoded ``CameraInfo`` messages (already at the image size)."""
    from dhc_hardware.camera.calibration import StereoCalibration
    return StereoCalibration.from_camera_info(left, right, source)


def calibration_difference(a, b):
    """Why two calibrations are not the same camera (``""`` if they agree to 1e-9 relative)."""
    if tuple(a.size) != tuple(b.size):
        return f"image size {tuple(b.size)} vs {tuple(a.size)} px"
    out = []
    for name in ("P1", "P2", "K1", "K2", "R1", "R2"):
        x, y = np.asarray(getattr(a, name), float), np.asarray(getattr(b, name), float)
        if not np.allclose(x, y, rtol=1e-9, atol=1e-9):
            out.append(f"{name} {np.round(y.ravel(), 4).tolist()} vs {np.round(x.ravel(), 4).tolist()}")
    for name in ("D1", "D2"):
        x, y = np.asarray(getattr(a, name), float).ravel(), np.asarray(getattr(b, name), float).ravel()
        n = max(x.size, y.size)
        x, y = np.pad(x, (0, n - x.size)), np.pad(y, (0, n - y.size))
        if not np.allclose(x, y, rtol=1e-9, atol=1e-9):
            out.append(f"{name} {np.round(y, 5).tolist()} vs {np.round(x, 5).tolist()}")
    return "; ".join(out)
