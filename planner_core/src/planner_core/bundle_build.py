"""Building a policy bundle from a scenario (``dhc-plan build``).

Pipeline
--------
1. Cluster the landmarks: :func:`planner_core.clustering.bisect_clusters` on the prior
   means (first ``d`` coordinates: the plane for polar grids, 3-D for shells).
2. Local DPs: the local problem of a landmark depends only on its template (with the
   resolved heading), its prior covariance, the sensor and, for planar spaces, the
   landmark height above the plane (the rig height is fixed) — not on where the landmark
   is, since the measurement model depends on the relative position only. So one
   reference problem per distinct key ``(template, heading, prior, height)`` is solved
   with the landmark at the origin, and every landmark gets that solution translated
   to its mean (``dataclasses.replace`` with ``PoseSpace.translated``).
3. Cluster DPs: :func:`planner_core.cluster_dp.solve_cluster` per cluster.
4. The manifest and arrays are written atomically (:mod:`planner_core.bundle_io`) and
   the bundle is loaded back (fully validated) and returned.

Steps 2 and 3 run in ``workers`` processes (``concurrent.futures.ProcessPoolExecutor``,
largest jobs first); ``workers=1`` runs everything in this process. Workers are forked
(on Linux; elsewhere spawned, which requires the caller's main module to be importable
without side effects) before the progress bar's thread exists. A tqdm bar on stderr
counts the solves. Results do not depend on ``workers`` (a worker that dies, e.g. out
of memory, raises :class:`~planner_core.errors.SolverError`).
"""
import concurrent.futures
import concurrent.futures.process
import dataclasses
import datetime
import importlib.metadata
import logging
import multiprocessing
import sys
import time

import numpy as np
from tqdm import tqdm

from .bundle import FORMAT_NAME, FORMAT_VERSION, load_bundle
from .bundle_io import check_target, write_bundle_dir
from .errors import PlannerConfigError, SolverError
from .scenario import TWICE_VIEWING_ANGLES, Scenario, load_scenario

__all__ = ["build_bundle", "local_key", "count_viewing_angles", "LocalSpec"]

logger = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True, eq=False)
class LocalSpec:
    """Everything one reference local DP depends on (picklable, sent to workers)."""

    template: object
    heading_deg: float
    height: float
    prior_cov: np.ndarray
    sensor: object
    covariance: object
    dp: object


def local_key(scenario, landmark):
    """Key of the distinct local problem of ``landmark`` (see the module docstring)."""
    t = scenario.template(landmark.template)
    cov = np.round(np.asarray(landmark.covariance, dtype=float), 15)
    if t.dimension == 2:
        return (t.name, round(float(landmark.heading_deg), 9), round(float(landmark.mean[2]), 12),
                cov[:2, :2].tobytes())
    return (t.name, None, None, cov.tobytes())


def count_viewing_angles(pose_space):
    """Distinct bearings from the landmark to the poses (planar: angles; 3-D: directions)."""
    rel = np.asarray(pose_space.positions, float) - np.asarray(pose_space.center, float)
    norm = np.linalg.norm(rel, axis=1)
    rel = rel[norm > 0] / norm[norm > 0, None]
    if rel.shape[1] == 2:
        ang = np.round(np.degrees(np.arctan2(rel[:, 1], rel[:, 0])) % 360.0, 6) % 360.0
        return int(np.unique(ang).size)
    return int(np.unique(np.round(rel, 9), axis=0).shape[0])


def _pose_space(spec):
    from .pose_spaces import hemispherical_shells, polar_grid  # noqa: PLC0415
    t = spec.template
    if t.dimension == 3:
        return hemispherical_shells(np.zeros(3), t.n_views, np.array(t.radii), t.seed)
    return polar_grid(np.zeros(2), t.r_min, t.r_max, t.n_radii, t.step_deg, t.shape,
                      heading_deg=spec.heading_deg, section_deg=t.section_deg,
                      camera_height=t.camera_height)


def local_problem(spec):
    """The reference :class:`~planner_core.local_dp.LocalProblem` of ``spec`` (landmark at 0).

    Returns
    -------
    (LocalProblem, dict)
        The problem and the resolved ``{"n_t": int, "lambda_max": float}``.
    """
    from .covariance_space import (Anchor, CovarianceSpace, CovarianceSpaceConfig,  # noqa: PLC0415
                                   lambda_max_bound)
    from .local_dp import LocalProblem, measurement_table  # noqa: PLC0415
    poses = _pose_space(spec)
    planar = poses.d == 2
    n = 2 if planar else 3
    mean = np.array([0.0, 0.0, spec.height]) if planar else np.zeros(3)
    prior = np.asarray(spec.prior_cov, dtype=float)[:n, :n]
    camera = spec.sensor.camera()
    probe = LocalProblem(poses, CovarianceSpace(CovarianceSpaceConfig(1, 1, 1, 1.0, 1.0, 1.0, 0, n)),
                         camera, spec.sensor.pixel_cov, prior, spec.dp.rho, spec.dp.gamma,
                         planar=planar, prior_mean=mean)
    c = spec.covariance
    n_t = 2 * count_viewing_angles(poses) if c.n_t == TWICE_VIEWING_ANGLES else int(c.n_t)
    q, visible = measurement_table(probe)
    if not np.any(visible):
        raise PlannerConfigError(f"templates.{spec.template.name}",
                                 "the landmark is visible from no pose of this local space")
    lam = lambda_max_bound(q, probe.prior_cov) if c.lambda_max == "auto" else float(c.lambda_max)
    cfg = CovarianceSpaceConfig(c.n_l, c.n_a, n_t, c.kappa_l, c.kappa_a, lam, c.seed, n,
                                direction_rule=c.direction_rule, rounding=c.rounding,
                                exact_depth=c.exact_depth)
    anchor = Anchor(probe.prior_cov, q, visible) if c.exact_depth else None
    problem = LocalProblem(poses, CovarianceSpace(cfg, anchor), camera, spec.sensor.pixel_cov, prior,
                           spec.dp.rho, spec.dp.gamma, planar=planar, prior_mean=mean,
                           objective=spec.dp.objective, observe=spec.dp.observe,
                           allow_stay=spec.dp.allow_stay,
                           residual_weight=spec.dp.residual_weight)
    return problem, {"n_t": int(n_t), "lambda_max": float(lam)}


def solve_local_spec(spec):
    """Worker job: solve the reference local DP of ``spec``; returns (LocalSolution, info)."""
    from .local_dp import solve_local  # noqa: PLC0415
    problem, info = local_problem(spec)
    solution = solve_local(problem, tol=spec.dp.tolerance)
    return solution, info


def solve_cluster_job(refs, members, offsets, ids, rho, gamma):
    """Worker job: translate the reference solutions and solve one cluster DP.

    Parameters
    ----------
    refs : list of LocalSolution
        Distinct reference solutions used by this cluster.
    members : list of int
        For every landmark of the cluster, the index into ``refs``.
    offsets : ndarray, shape ``(m, d)``
        Pose-space centre of every landmark.
    ids : ndarray of int, shape ``(m,)``
        Global landmark ids.
    """
    from .cluster_dp import PhiTableCache, solve_cluster  # noqa: PLC0415
    sols = [dataclasses.replace(refs[r], pose_space=refs[r].pose_space.translated(off))
            for r, off in zip(members, offsets)]
    return solve_cluster(sols, rho, gamma, landmark_ids=np.asarray(ids, dtype=np.int64),
                         cache=PhiTableCache())


class _Runner:
    """Runs jobs in a process pool (workers > 1) or inline, with one shared progress bar."""

    def __init__(self, workers):
        self.bar = None
        self.pool = None
        if workers > 1:
            method = "fork" if sys.platform.startswith("linux") else "spawn"
            self.pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context(method))
            self.pool.submit(int).result()      # start (fork) every worker now

    def map(self, fn, jobs, sizes):
        """Results of ``fn(*job)`` for every job, in job order (largest ``sizes`` first)."""
        order = sorted(range(len(jobs)), key=lambda k: -sizes[k])
        results = [None] * len(jobs)
        if self.pool is None:
            for k in order:
                results[k] = fn(*jobs[k])
                self.bar.update(1)
            return results
        futures = {self.pool.submit(fn, *jobs[k]): k for k in order}
        try:
            for fut in concurrent.futures.as_completed(futures):
                results[futures[fut]] = fut.result()
                self.bar.update(1)
        except concurrent.futures.process.BrokenProcessPool as exc:
            raise SolverError(f"a bundle worker process died ({exc})") from None
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
        return results

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


def _planner_version():
    """Installed planner_core version (the package metadata, not ``__init__``)."""
    try:
        return importlib.metadata.version("planner_core")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _check_workers(workers):
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise PlannerConfigError("workers", f"must be an integer >= 1, got {workers!r}")
    return int(workers)


def build_bundle(scenario, out_dir, workers=2, progress=True):
    """Solve every local and cluster DP of a scenario and write its bundle atomically.

    Parameters
    ----------
    scenario : Scenario, dict, str or path-like
        A loaded scenario, a document, a YAML file or a shipped scenario name.
    out_dir : path-like
        Bundle directory (created; an existing bundle or empty directory is replaced
        atomically; anything else is refused with a BundleError).
    workers : int
        Worker processes (1: solve in this process).
    progress : bool
        Show a tqdm progress bar on stderr.

    Returns
    -------
    Bundle
        The bundle as written, loaded back through :func:`~planner_core.bundle.load_bundle`.

    Raises
    ------
    PlannerConfigError
        Invalid scenario or ``workers``.
    BundleError
        ``out_dir`` exists and is not a bundle.
    SolverError
        A solver produced non-finite results.
    """
    from .bundle_manifest import assemble  # noqa: PLC0415
    from .clustering import bisect_clusters  # noqa: PLC0415
    t0 = time.perf_counter()
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    workers = _check_workers(workers)
    check_target(out_dir)
    d = scenario.dimension
    c = scenario.clustering
    clusters = bisect_clusters(scenario.means[:, :d], c.max_size, axis=c.axis, split=c.split)
    key_index, key_of, first = {}, [], []
    for row, lm in enumerate(scenario.landmarks):
        k = key_index.setdefault(local_key(scenario, lm), len(key_index))
        if k == len(first):
            first.append(row)
        key_of.append(k)
    specs = []
    for row in first:
        lm = scenario.landmarks[row]
        specs.append(LocalSpec(template=scenario.template(lm.template), heading_deg=lm.heading_deg,
                               height=float(lm.mean[2]), prior_cov=lm.covariance,
                               sensor=scenario.sensor, covariance=scenario.covariance,
                               dp=scenario.dp))
    logger.info("%s: %d landmarks, %d clusters, %d distinct local problems, %d worker(s)",
                scenario.name, len(scenario.landmarks), len(clusters), len(specs), workers)
    workers = min(workers, max(len(specs), len(clusters)))
    runner = _Runner(workers)
    try:
        runner.bar = tqdm(total=len(specs) + len(clusters), desc=f"bundle {scenario.name}",
                          unit="solve", file=sys.stderr, disable=not progress,
                          mininterval=0.5)
        t_local = time.perf_counter()
        locals_ = runner.map(solve_local_spec, [(s,) for s in specs], [1] * len(specs))
        t_local = time.perf_counter() - t_local
        t_cluster = time.perf_counter()
        jobs = []
        for idx in clusters:
            used = sorted({key_of[i] for i in idx})
            refs = [locals_[k][0] for k in used]
            members = [used.index(key_of[i]) for i in idx]
            offsets = np.array([scenario.landmarks[i].mean[:d] for i in idx])
            ids = np.array([scenario.landmarks[i].id for i in idx], dtype=np.int64)
            jobs.append((refs, members, offsets, ids, scenario.dp.rho, scenario.dp.gamma))
        solutions = runner.map(solve_cluster_job, jobs, [len(idx) for idx in clusters])
        t_cluster = time.perf_counter() - t_cluster
    finally:
        runner.close()
        if runner.bar is not None:
            runner.bar.close()
    timing = {"local_seconds": t_local, "cluster_seconds": t_cluster,
              "total_seconds": time.perf_counter() - t0, "workers": workers}
    manifest, arrays = assemble(scenario, clusters, key_of, specs, locals_, solutions, timing)
    manifest.update(format=FORMAT_NAME, format_version=f"{FORMAT_VERSION[0]}.{FORMAT_VERSION[1]}",
                    planner_version=_planner_version(),
                    created_utc=datetime.datetime.now(datetime.timezone.utc)
                    .strftime("%Y-%m-%dT%H:%M:%SZ"))
    path = write_bundle_dir(out_dir, manifest, arrays)
    logger.info("bundle %s written in %.2f s", path, time.perf_counter() - t0)
    return load_bundle(path)

