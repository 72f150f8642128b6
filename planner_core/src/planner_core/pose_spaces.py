"""Local pose spaces W (robot positions around one landmark).

* :func:`hemispherical_shells` — §VI-A: views on concentric upper hemispheres around the
  landmark (177 views on six shells of radii 20..40 baselines).
* :func:`polar_grid` — §VII: planar section / semicircle / full-circle polar grids
  (radii 0.30..0.50 m, five radii, 15 degree steps in the experiments).

The boundary of a pose space (the local entry points E_i of §IV) is the set of poses
lying on the boundary of the convex hull of all positions: every point within
``1e-9 * diameter`` of a supporting facet of the hull (``scipy.spatial.ConvexHull``), so
points on a hull edge between two vertices count too.
"""
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .errors import PlannerConfigError

__all__ = ["PoseSpace", "hemispherical_shells", "polar_grid", "hull_boundary", "shell_counts",
           "MAX_POSES"]

#: Largest pose space accepted (a local DP keeps ``N_W x N_W`` distances and
#: ``N_C x N_W`` tables; §VI uses 177 poses, §VII about 100). Larger requests are
#: configuration errors, not memory exhaustion.
MAX_POSES = 10_000

#: Golden angle, rad (Fibonacci spiral).
_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))


def hull_boundary(positions, rel_tol=1e-9):
    """Indices of the points on the boundary of the convex hull of ``positions``.

    Parameters
    ----------
    positions : array_like, shape ``(N, d)``

    Returns
    -------
    ndarray of int
        Sorted indices. If the points are affinely degenerate (fewer than ``d + 1``
        points in general position) every point is on the boundary.
    """
    pts = np.asarray(positions, dtype=float)
    if len(pts) <= pts.shape[1]:
        return np.arange(len(pts))
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return np.arange(len(pts))
    diam = float(np.max(np.ptp(pts, axis=0)))
    eq = hull.equations                      # (F, d + 1): normal . x + offset <= 0 inside
    dist = pts @ eq[:, :-1].T + eq[:, -1]
    on = np.any(np.abs(dist) <= rel_tol * max(diam, 1e-300), axis=1)
    on[hull.vertices] = True
    return np.nonzero(on)[0]


@dataclass(frozen=True, eq=False)
class PoseSpace:
    """A finite local pose space W around one landmark.

    Parameters
    ----------
    positions : ndarray, shape ``(N_W, d)``
        World coordinates of the poses (d = 2 planar or 3).
    center : ndarray, shape ``(d,)``
        Landmark prior mean the camera looks at (for d = 2 its planar part).
    kind : str
        ``"hemispherical_shells"``, ``"section"``, ``"semicircle"`` or ``"circle"`` (free text
        for custom spaces).
    boundary : ndarray of int
        Indices of the poses on the boundary of the convex hull (entry points E_i).
    camera_height : float
        For d = 2: height of the rig above the plane (the landmark height is given by the
        3-D prior mean of the problem). Unused for d = 3.
    radii : ndarray, shape ``(N_W,)``, optional
        Range of each pose to ``center`` (computed if omitted).
    """

    positions: np.ndarray
    center: np.ndarray
    kind: str
    boundary: np.ndarray
    camera_height: float = 0.0
    radii: np.ndarray = None

    def __post_init__(self):
        pos = np.array(self.positions, dtype=float)
        if pos.ndim != 2 or pos.shape[0] == 0 or pos.shape[1] not in (2, 3):
            raise PlannerConfigError("pose_space.positions",
                                     f"must be a non-empty (N, 2) or (N, 3) array, got shape {pos.shape}")
        if not np.all(np.isfinite(pos)):
            raise PlannerConfigError("pose_space.positions", "must be finite")
        center = np.array(self.center, dtype=float)
        if center.shape != (pos.shape[1],) or not np.all(np.isfinite(center)):
            raise PlannerConfigError("pose_space.center", f"must be a finite vector of length {pos.shape[1]}")
        boundary = np.array(self.boundary, dtype=np.int64).reshape(-1)
        if boundary.size == 0 or boundary.min() < 0 or boundary.max() >= len(pos):
            raise PlannerConfigError("pose_space.boundary", "must be non-empty indices into positions")
        if not np.isfinite(self.camera_height):
            raise PlannerConfigError("pose_space.camera_height", "must be finite")
        radii = np.linalg.norm(pos - center, axis=1) if self.radii is None else np.array(self.radii, float)
        for name, arr in (("positions", pos), ("center", center), ("boundary", boundary), ("radii", radii)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "camera_height", float(self.camera_height))

    @property
    def d(self):
        """Dimension of the positions (2 or 3)."""
        return self.positions.shape[1]

    @property
    def size(self):
        """``N_W``."""
        return len(self.positions)

    def __len__(self):
        return self.size

    def camera_positions(self):
        """3-D rig positions, shape ``(N_W, 3)`` (d = 2: ``[x, y, camera_height]``)."""
        if self.d == 3:
            return np.array(self.positions)
        return np.column_stack([self.positions, np.full(self.size, self.camera_height)])

    def distances(self):
        """Euclidean distance matrix ``psi(w, w')``, shape ``(N_W, N_W)``."""
        diff = self.positions[:, None, :] - self.positions[None, :, :]
        return np.sqrt(np.sum(diff * diff, axis=-1))

    def translated(self, offset):
        """The same pose space moved by ``offset`` (shape ``(d,)``)."""
        off = np.asarray(offset, dtype=float)
        if off.shape != (self.d,) or not np.all(np.isfinite(off)):
            raise PlannerConfigError("pose_space.offset", f"must be a finite vector of length {self.d}")
        return PoseSpace(self.positions + off, self.center + off, self.kind, self.boundary,
                         self.camera_height, self.radii)


def shell_counts(n_views, radii):
    """Views per shell, proportional to the shell area ``r^2``, summing to ``n_views``.

    Largest-remainder rounding (ties to the inner shell); every shell gets at least one
    view when ``n_views >= len(radii)``.
    """
    r2 = np.asarray(radii, dtype=float) ** 2
    quota = n_views * r2 / r2.sum()
    counts = np.floor(quota).astype(int)
    order = np.argsort(-(quota - counts), kind="stable")
    counts[order[: n_views - counts.sum()]] += 1
    if n_views >= len(counts):
        while np.any(counts == 0):
            counts[np.argmax(counts)] -= 1
            counts[np.argmin(counts)] += 1
    return counts


def hemispherical_shells(center, n_views=177, radii=(20.0, 24.0, 28.0, 32.0, 36.0, 40.0), seed=0):
    """§VI-A pose space: views on concentric upper hemispheres around ``center``.

    The views are split over the shells proportionally to ``r^2`` (:func:`shell_counts`:
    13, 18, 24, 32, 40, 50 for the defaults). On each shell of ``m`` views they are placed
    by a Fibonacci spiral, uniform in area on the upper hemisphere: elevation
    ``z_k = r (1 - (k + 1/2) / m)`` and azimuth ``phi_k = k * golden_angle + phi_0``, with
    a per-shell azimuth offset ``phi_0`` drawn from ``numpy.random.default_rng(seed)``
    (the paper's "randomly distributed viewpoints", made deterministic and well spread).

    Parameters
    ----------
    center : array_like, shape ``(3,)``
        Landmark prior mean.
    n_views : int
    radii : array_like, shape ``(S,)``
        Shell radii (units of the baseline), > 0; default ``np.linspace(20, 40, 6)``.
    seed : int

    Returns
    -------
    PoseSpace
        ``kind = "hemispherical_shells"``, poses ordered shell by shell (inner first).
    """
    center = np.asarray(center, dtype=float)
    if center.shape != (3,) or not np.all(np.isfinite(center)):
        raise PlannerConfigError("pose_space.center", "must be a finite 3-vector")
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if radii.size == 0 or not np.all(np.isfinite(radii)) or np.any(radii <= 0):
        raise PlannerConfigError("pose_space.radii", "must be a non-empty list of positive radii")
    if not (isinstance(n_views, (int, np.integer)) and 1 <= n_views <= MAX_POSES):
        raise PlannerConfigError("pose_space.n_views", f"must be an integer in [1, {MAX_POSES}], "
                                                       f"got {n_views!r}")
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(0.0, 2.0 * np.pi, size=radii.size)
    pts, rad = [], []
    for r, m, phi0 in zip(radii, shell_counts(n_views, radii), offsets):
        k = np.arange(m)
        z = 1.0 - (k + 0.5) / m
        rho = np.sqrt(1.0 - z * z)
        phi = phi0 + k * _GOLDEN
        pts.append(r * np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z]))
        rad.append(np.full(m, r))
    positions = np.concatenate(pts) + center
    return PoseSpace(positions, center, "hemispherical_shells", hull_boundary(positions),
                     0.0, np.concatenate(rad))


def polar_grid(center, r_min=0.30, r_max=0.50, n_radii=5, step_deg=15.0, kind="circle",
               heading_deg=0.0, section_deg=90.0, camera_height=0.0):
    """§VII planar pose space: a polar grid around ``center``.

    Angles are ``heading +- span/2`` in steps of ``step_deg`` with ``span = section_deg``
    (``"section"``), 180 (``"semicircle"``) or 360 degrees (``"circle"``, no duplicated
    end angle); radii are ``n_radii`` equally spaced values in ``[r_min, r_max]``.

    Parameters
    ----------
    center : array_like, shape ``(2,)``
        Planar landmark prior mean.
    r_min, r_max : float
        Radii, length unit of the model (metres in §VII), ``0 < r_min <= r_max``.
    n_radii : int
    step_deg : float
        Angular increment, degrees (> 0).
    kind : {"section", "semicircle", "circle"}
    heading_deg : float
        Direction of the middle of the section / semicircle, degrees from world x.
    section_deg : float
        Opening of a ``"section"``, degrees, in (0, 360].
    camera_height : float
        Height of the rig above the plane (same unit).

    Returns
    -------
    PoseSpace
        Poses ordered angle-major (all radii of the first angle, then the next, ...).
    """
    center = np.asarray(center, dtype=float)
    if center.shape != (2,) or not np.all(np.isfinite(center)):
        raise PlannerConfigError("pose_space.center", "must be a finite 2-vector")
    if not (np.isfinite(r_min) and np.isfinite(r_max) and 0 < r_min <= r_max):
        raise PlannerConfigError("pose_space.r_min", f"need 0 < r_min <= r_max, got {r_min!r}, {r_max!r}")
    if not (isinstance(n_radii, (int, np.integer)) and n_radii >= 1):
        raise PlannerConfigError("pose_space.n_radii", f"must be a positive integer, got {n_radii!r}")
    if not (np.isfinite(step_deg) and step_deg > 0):
        raise PlannerConfigError("pose_space.step_deg", f"must be positive, got {step_deg!r}")
    if not np.isfinite(heading_deg):
        raise PlannerConfigError("pose_space.heading_deg", "must be finite")
    if not np.isfinite(camera_height):
        raise PlannerConfigError("pose_space.camera_height", "must be finite")
    if kind == "circle":
        span = 360.0
    elif kind in ("section", "semicircle"):
        span = 180.0 if kind == "semicircle" else section_deg
        if not (np.isfinite(span) and 0 < span <= 360):
            raise PlannerConfigError("pose_space.section_deg", f"must be in (0, 360], got {span!r}")
    else:
        raise PlannerConfigError("pose_space.kind", f"must be section, semicircle or circle, got {kind!r}")
    if n_radii * (span / step_deg + 1.0) > MAX_POSES:
        raise PlannerConfigError("pose_space.step_deg", f"{n_radii} radii at {step_deg!r} degree "
                                                        f"steps exceed {MAX_POSES} poses")
    if kind == "circle":
        n_ang = max(int(round(360.0 / step_deg)), 1)
        angles = heading_deg + step_deg * np.arange(n_ang)
    else:
        n_ang = int(np.floor(span / step_deg + 1e-9)) + 1
        angles = heading_deg - span / 2.0 + step_deg * np.arange(n_ang)
    radii = np.linspace(r_min, r_max, n_radii)
    a = np.deg2rad(angles)[:, None]
    x = (radii[None, :] * np.cos(a)).reshape(-1)
    y = (radii[None, :] * np.sin(a)).reshape(-1)
    positions = np.column_stack([x, y]) + center
    rad = np.tile(radii, len(angles))
    return PoseSpace(positions, center, kind, hull_boundary(positions), camera_height, rad)
