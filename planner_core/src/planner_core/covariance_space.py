"""Discretized covariance space C of §III-A (eqs. 5-8) and its projection Pi_C.

Layout of the states
--------------------
Index 0 is the artificial zero covariance (the absorbing "estimation complete" state).
The other ``N_A * sum_lambda |T_lambda|`` states are stored in blocks, for the
eigenvalues of L in increasing order, then the ratios of A in increasing order, then the
directions of T_lambda::

    index = 1 + 3 * sum_{i' < i} |T_{lambda_i'}| + j * |T_{lambda_i}| + k     (N_A = 3)

so that ``lambda_index``, ``alpha_index`` and ``direction_index`` of a state can be read
from the arrays of the same names.

Choices the paper leaves open (all documented here and in :meth:`CovarianceSpace.project_many`):

* "closest" is measured in **linear** distance by default (``rounding="linear"``), both
  for ``lambda_max`` against ``L u {0}`` and for ``lambda_min / lambda_max`` against ``A``.
  Hence a covariance maps to the zero state exactly when ``lambda_max < min(L) / 2``, the
  paper's tolerance. With ``rounding="log"`` the cut between two neighbouring elements of
  the log-spaced sets L and A is their geometric mean (closest in log distance); the
  zero-state cut stays ``min(L) / 2``. Linear rounding of a log-spaced set rounds down by
  up to a factor ``exp(kappa_L / N_L)`` (4.5 for §VI-A), and repeated updates from the
  rounded state compound it: the DP then believes the uncertainty lower than the exact KF
  covariance (vi-b-queens: the exact ``lambda_max`` was up to 120x the threshold when the
  projected state reached 0).
* ``|T_lambda| = ceil(lambda / lambda_max N_T)`` (the paper's equal-area rule,
  ``direction_rule="area"``, default) or ``N_T`` at every level (``direction_rule="uniform"``).
  The area rule leaves 1-5 directions at the small eigenvalues where stereo covariances
  are thin cigars (eigenvalue ratios ~1e-3 at 20-40 baselines); the rounding of the
  direction then mis-aligns the cigar by tens of degrees and a later view seems to gain
  information it does not. The uniform rule keeps the same angular resolution at every
  level (a sensor-adapted choice, as §VII adapts ``N_T`` to the viewing angles); the
  levels share one set of directions (seed ``seed``), computed once.
* ``rounding="cover"`` (not in the paper): Pi_C returns the smallest state of the grid
  that *covers* the covariance, ``f(lambda', alpha', u') >= Sigma`` in the Loewner order:
  ``lambda'`` is the smallest level of L at or above ``lambda_max``, ``u'`` the closest
  direction as in the paper, ``alpha'`` the smallest ratio of A for which the cover holds
  (``alpha = 1``, ``lambda' I``, always does). The Riccati map is monotone, so a believed
  state that covers the exact KF covariance still covers it after the next update: the DP
  is never optimistic (up to states above ``max(L)``, clipped to ``max(L) I``), and reaching
  the zero state certifies ``lambda_max < min(L) / 2`` for the exact filter too. Since the
  current state covers every posterior from it as well, the local DP's transition keeps the
  current state whenever the grid's cover has no smaller trace
  (:func:`planner_core.local_dp.transition_tables`): the trace strictly decreases along
  every transition and the covariance graph is acyclic up to self loops.
* ``exact_depth = D > 0`` (not in the paper; needs an ``anchor``, see
  :class:`CovarianceSpace`): the reachable covariances of the first ``D`` observations,
  ``Sigma_0`` and its posteriors after every set of at most ``D`` views (the KF update is
  order-independent), are added to C as exact states, with exact transitions between them;
  from a depth-``D`` state and from every other state Pi_C rounds into the grid as
  configured. At 20-40 baselines a first stereo view leaves a cigar with eigenvalue ratios
  of 1e-4 to 3e-3 and two different minor eigenvalues, which no grid of (5)-(8) of a
  tractable size represents to a factor 2; after it the posteriors are small and far
  rounder.
* Directions of T_lambda come from an electrostatic simulation of ``|T_lambda|`` charges
  together with their antipodes on the unit sphere (the radius ``sqrt(lambda)`` of the
  paper only scales the sphere and does not change the unit directions), i.e. Coulomb
  repulsion on RP^{n-1}. One charge of every antipodal pair is kept (the upper
  hemisphere: last non-negligible coordinate positive). For ``n = 2`` the equilibrium is
  known in closed form and produced exactly: angles ``pi k / m``, ``k = 0..m-1``.
* ``f(lambda, 1, u) = lambda I`` for every u, so the ``|T_lambda|`` states with
  ``alpha = 1`` share one matrix. They are kept (the paper counts them in N_C) but Pi_C
  maps every covariance whose ratio rounds to 1 to the canonical direction ``k = 0``; the
  other duplicates are unreachable.
"""
from dataclasses import dataclass

import numpy as np

from .covariance_exact import Anchor, reachable_states
from .errors import MeasurementError, PlannerConfigError
from .smallsym import components, principal_eig_components

__all__ = ["CovarianceSpaceConfig", "CovarianceSpace", "Anchor", "covariance_from_params",
           "log_eigenvalues", "log_ratios", "repulsion_directions", "lambda_max_bound"]

DIRECTION_RULES = ("area", "uniform")
ROUNDINGS = ("linear", "log", "cover")
#: Largest ``exact_depth`` accepted (``|W|^D / D!`` exact states).
MAX_EXACT_DEPTH = 2


@dataclass(frozen=True)
class CovarianceSpaceConfig:
    """Parameters of the covariance space C.

    Parameters
    ----------
    n_l : int
        ``N_L``, number of principal eigenvalues (eq. 5), >= 1.
    n_a : int
        ``N_A``, number of eigenvalue ratios (eq. 6), >= 1.
    n_t : int
        ``N_T``, number of principal directions for ``lambda = lambda_max``, >= 1.
    kappa_l, kappa_a : float
        Sampling gains of eqs. 5 and 6, > 0.
    lambda_max : float
        Largest principal eigenvalue (units of length^2), > 0 and finite. Either given
        explicitly (the §VI-A preset: ``lambda_max = beta = 1``) or computed with
        :func:`lambda_max_bound` (eq. 4).
    seed : int
        Seed of the electrostatic simulation (n = 3).
    n : int
        Dimension of the hidden state, 2 or 3.
    direction_rule : {"area", "uniform"}
        ``|T_lambda|``: the paper's ``ceil(lambda / lambda_max N_T)`` or ``N_T`` for every
        lambda (see the module docstring).
    rounding : {"linear", "log", "cover"}
        Distance in which Pi_C rounds ``lambda_max`` to L and the ratio to A, or the
        smallest covering state (see the module docstring).
    exact_depth : int
        Number of first observations whose posteriors are exact states (0 = the paper's
        space; at most 2; needs an anchor).
    """

    n_l: int
    n_a: int
    n_t: int
    kappa_l: float
    kappa_a: float
    lambda_max: float
    seed: int = 0
    n: int = 3
    direction_rule: str = "area"
    rounding: str = "linear"
    exact_depth: int = 0

    def __post_init__(self):
        for name in ("n_l", "n_a", "n_t"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1):
                raise PlannerConfigError(f"covariance.{name}", f"must be an integer >= 1, got {v!r}")
        for name in ("kappa_l", "kappa_a", "lambda_max"):
            v = getattr(self, name)
            try:
                ok = bool(np.isfinite(v) and v > 0)
            except TypeError:
                ok = False
            if not ok:
                raise PlannerConfigError(f"covariance.{name}", f"must be positive and finite, got {v!r}")
        if not (isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool)):
            raise PlannerConfigError("covariance.seed", f"must be an integer, got {self.seed!r}")
        if self.n not in (2, 3) or isinstance(self.n, bool):
            raise PlannerConfigError("covariance.n", f"must be 2 or 3, got {self.n!r}")
        if self.direction_rule not in DIRECTION_RULES:
            raise PlannerConfigError("covariance.direction_rule",
                                     f"must be one of {DIRECTION_RULES}, got {self.direction_rule!r}")
        if self.rounding not in ROUNDINGS:
            raise PlannerConfigError("covariance.rounding",
                                     f"must be one of {ROUNDINGS}, got {self.rounding!r}")
        d = self.exact_depth
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d <= MAX_EXACT_DEPTH:
            raise PlannerConfigError("covariance.exact_depth",
                                     f"must be an integer in [0, {MAX_EXACT_DEPTH}], got {d!r}")


def lambda_max_bound(measurement_covs, prior_cov):
    """``lambda_max`` from eq. 4 when it is not given explicitly.

    Eq. 4 bounds the principal eigenvalue of every covariance reachable by an
    observation by ``max_p tr Q(x_hat, p)``; the prior itself must be representable
    too, so the bound returned is ``max(max_p tr Q(x_hat, p), lambda_max(Sigma_0))``.

    Parameters
    ----------
    measurement_covs : array_like, shape ``(N, n, n)``
        ``Q`` at every pose; NaN rows (pose without a measurement) are ignored.
    prior_cov : array_like, shape ``(n, n)``

    Returns
    -------
    float
    """
    q = np.asarray(measurement_covs, dtype=float)
    tr = np.trace(q, axis1=-2, axis2=-1)
    tr = tr[np.isfinite(tr)]
    prior_max = float(np.linalg.eigvalsh(np.asarray(prior_cov, dtype=float))[-1])
    q_max = float(tr.max()) if tr.size else 0.0
    return max(q_max, prior_max)


def log_eigenvalues(n_l, kappa_l, lambda_max):
    """Eq. 5: ``L = {lambda_max exp(kappa_L (i - N_L) / N_L), i = 1..N_L}`` (increasing)."""
    i = np.arange(1, n_l + 1, dtype=float)
    return lambda_max * np.exp(kappa_l * (i - n_l) / n_l)


def log_ratios(n_a, kappa_a):
    """Eq. 6: ``A = {exp(kappa_A (i - N_A) / N_A), i = 1..N_A}`` (increasing, last = 1)."""
    i = np.arange(1, n_a + 1, dtype=float)
    return np.exp(kappa_a * (i - n_a) / n_a)


def _canonical_hemisphere(u, tol=1e-9):
    """Flip rows of ``u`` (m, n) so the last coordinate above ``tol`` in magnitude is positive."""
    u = np.array(u, dtype=float)
    sign = np.zeros(len(u))
    for col in range(u.shape[1] - 1, -1, -1):
        undecided = sign == 0
        c = u[:, col]
        sign[undecided & (c > tol)] = 1.0
        sign[undecided & (c < -tol)] = -1.0
    sign[sign == 0] = 1.0
    return u * sign[:, None]


def _coulomb_energy_grad(x):
    """Energy and gradient of m charges ``x`` plus their antipodes (pairs counted once)."""
    dm = x[:, None, :] - x[None, :, :]
    dp = x[:, None, :] + x[None, :, :]
    rm = np.linalg.norm(dm, axis=-1)
    rp = np.linalg.norm(dp, axis=-1)
    np.fill_diagonal(rm, np.inf)
    np.fill_diagonal(rp, np.inf)   # a charge and its own antipode: constant distance 2
    energy = 0.5 * (np.sum(1.0 / rm) + np.sum(1.0 / rp))
    grad = -np.sum(dm / rm[..., None] ** 3, axis=1) - np.sum(dp / rp[..., None] ** 3, axis=1)
    return energy, grad


def repulsion_directions(m, n, seed=0, iterations=400):
    """Unit principal directions by electrostatic repulsion on RP^{n-1}.

    ``m`` charges and their ``m`` antipodes repel each other with a Coulomb (1/r)
    potential on the unit sphere S^{n-1}; a projected gradient descent with adaptive
    step (halved on energy increase, grown by 10% otherwise) runs for ``iterations``
    steps from a seeded random start. One charge of every antipodal pair is returned
    (upper hemisphere). For ``n = 2`` the exact equilibrium ``theta_k = pi k / m`` is
    returned (independent of ``seed``).

    Parameters
    ----------
    m : int
        Number of directions (>= 1).
    n : int
        Dimension, 2 or 3.
    seed : int
    iterations : int

    Returns
    -------
    ndarray, shape ``(m, n)``
        Unit vectors, deterministic for ``(m, n, seed)``.
    """
    if n == 2:
        theta = np.pi * np.arange(m) / m
        return _canonical_hemisphere(np.stack([np.cos(theta), np.sin(theta)], axis=1))
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((m, n))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    if m == 1:
        return _canonical_hemisphere(x)
    step = 0.1 / np.sqrt(m)
    energy, grad = _coulomb_energy_grad(x)
    for _ in range(iterations):
        tangent = grad - np.sum(grad * x, axis=1, keepdims=True) * x
        scale = np.max(np.linalg.norm(tangent, axis=1))
        if scale <= 0:
            break
        trial = x - step * tangent / scale
        trial /= np.linalg.norm(trial, axis=1, keepdims=True)
        e_trial, g_trial = _coulomb_energy_grad(trial)
        if e_trial <= energy:
            x, energy, grad = trial, e_trial, g_trial
            step *= 1.1
        else:
            step *= 0.5
            if step < 1e-10:
                break
    return _canonical_hemisphere(x)


def covariance_from_params(lam, alpha, u):
    """Eq. 7: ``f(lambda, alpha, u) = lambda (u u^T + alpha (I - u u^T))``.

    This is ``lambda [u *] diag(1, alpha I) [u *]^T`` for any orthonormal completion
    ``*`` of ``u``; the closed form does not need the completion.

    Parameters
    ----------
    lam, alpha : array_like, shape ``(...)``
    u : array_like, shape ``(..., n)``
        Unit vectors.

    Returns
    -------
    ndarray, shape ``(..., n, n)``
    """
    lam = np.asarray(lam, dtype=float)[..., None, None]
    alpha = np.asarray(alpha, dtype=float)[..., None, None]
    u = np.asarray(u, dtype=float)
    n = u.shape[-1]
    uu = u[..., :, None] * u[..., None, :]
    return lam * (uu + alpha * (np.eye(n) - uu))


class CovarianceSpace:
    """The finite covariance space C of eq. 8 with the projection Pi_C.

    Parameters
    ----------
    config : CovarianceSpaceConfig
    anchor : Anchor, optional
        Prior and measurement table of the local problem; required when
        ``config.exact_depth > 0`` (ignored otherwise).

    Attributes
    ----------
    config : CovarianceSpaceConfig
    n : int
    lambdas : ndarray, shape ``(N_L,)``
        L of eq. 5, increasing; ``lambdas[-1] == lambda_max``.
    alphas : ndarray, shape ``(N_A,)``
        A of eq. 6, increasing; ``alphas[-1] == 1``.
    directions : list of ndarray, each ``(|T_lambda_i|, n)``
        T_lambda for every lambda of L; ``|T_lambda|`` is ``ceil(lambda / lambda_max * N_T)``
        (``direction_rule="area"``) or ``N_T`` (``"uniform"``, one shared set).
    matrices : ndarray, shape ``(N_C, n, n)``
        All states, index 0 = zero matrix, then the grid, then the exact states.
    lambda_index, alpha_index, direction_index : ndarray of int, shape ``(N_C,)``
        Parameters of each state (-1 for the zero state and the exact states).
    canonical : ndarray of int, shape ``(N_C,)``
        Index of the state Pi_C returns for each state's matrix (itself, except for the
        ``alpha = 1`` duplicates, which map to their ``k = 0`` twin).
    traces : ndarray, shape ``(N_C,)``
    zero_tolerance : float
        ``min(L) / 2``: covariances with a smaller principal eigenvalue project to 0.
    n_grid : int
        States of eq. 8 (zero state included); the exact states follow.
    exact_depth : ndarray of int, shape ``(N_C,)``
        Observations behind each exact state (0 = the prior), -1 for the grid.
    exact_next : ndarray of int, shape ``(N_C - n_grid, N_W)``
        Exact successor of every exact state from every pose (the zero state where the
        exact posterior is below the tolerance), ``-1`` where Pi_C rounds into the grid.
    """

    def __init__(self, config, anchor=None):
        if not isinstance(config, CovarianceSpaceConfig):
            raise PlannerConfigError("covariance", f"expected CovarianceSpaceConfig, got {type(config).__name__}")
        self.config = config
        self.n = config.n
        self.lambdas = log_eigenvalues(config.n_l, config.kappa_l, config.lambda_max)
        self.lambdas[-1] = config.lambda_max
        self.alphas = log_ratios(config.n_a, config.kappa_a)
        self.alphas[-1] = 1.0
        if config.direction_rule == "area":
            counts = np.ceil(self.lambdas / config.lambda_max * config.n_t - 1e-9).astype(int)
        else:
            counts = np.full(config.n_l, config.n_t, dtype=int)
        counts = np.maximum(counts, 1)
        if config.direction_rule == "uniform":          # one set, shared by every level
            shared = repulsion_directions(int(config.n_t), self.n, seed=config.seed)
            self.directions = [shared] * config.n_l
        else:
            self.directions = [repulsion_directions(int(m), self.n, seed=config.seed + i)
                               for i, m in enumerate(counts)]
        self.direction_counts = counts
        self.block_offsets = 1 + np.concatenate([[0], np.cumsum(config.n_a * counts)[:-1]])
        lam_idx, a_idx, d_idx, mats = [-1], [-1], [-1], [np.zeros((self.n, self.n))]
        for i, dirs in enumerate(self.directions):
            m = len(dirs)
            for j, alpha in enumerate(self.alphas):
                lam_idx.extend([i] * m)
                a_idx.extend([j] * m)
                d_idx.extend(range(m))
                mats.extend(covariance_from_params(np.full(m, self.lambdas[i]), np.full(m, alpha), dirs))
        self.n_grid = len(mats)
        self.zero_tolerance = 0.5 * float(self.lambdas[0])
        exact, depth_of, nxt = self._exact_states(anchor)
        n_exact = len(exact)
        self.lambda_index = np.array(lam_idx + [-1] * n_exact)
        self.alpha_index = np.array(a_idx + [-1] * n_exact)
        self.direction_index = np.array(d_idx + [-1] * n_exact)
        self.matrices = np.concatenate([np.array(mats), exact]) if n_exact else np.array(mats)
        self.matrices.setflags(write=False)
        self.traces = np.trace(self.matrices, axis1=1, axis2=2)
        self.exact_depth = np.concatenate([np.full(self.n_grid, -1), depth_of]).astype(np.intp)
        self.exact_next = nxt
        self.anchor = anchor if n_exact else None
        canon = np.arange(len(self.matrices))
        dup = (self.alpha_index == config.n_a - 1) & (self.direction_index > 0)
        canon[dup] = self.index_of(self.lambda_index[dup], self.alpha_index[dup], 0)
        self.canonical = canon
        self.canonical.setflags(write=False)
        levels = np.concatenate([[0.0], self.lambdas])
        self._lambda_cuts = 0.5 * (levels[1:] + levels[:-1])   # closest in linear distance
        self._alpha_cuts = 0.5 * (self.alphas[1:] + self.alphas[:-1])
        if config.rounding == "log":                           # closest in log distance
            self._lambda_cuts[1:] = np.sqrt(self.lambdas[1:] * self.lambdas[:-1])
            self._alpha_cuts = np.sqrt(self.alphas[1:] * self.alphas[:-1])
        elif config.rounding == "cover":                       # smallest level >= lambda_max
            self._lambda_cuts[1:] = self.lambdas[:-1] * (1.0 + 1e-12)

    def _exact_states(self, anchor):
        """Exact states of ``exact_depth`` (matrices, depth, successors in global indices)."""
        n = self.n
        depth = int(self.config.exact_depth)
        if depth == 0:
            return np.zeros((0, n, n)), np.zeros(0, dtype=np.intp), np.zeros((0, 0), dtype=np.intp)
        if not isinstance(anchor, Anchor):
            raise PlannerConfigError("covariance.exact_depth",
                                     f"exact_depth {depth} needs an Anchor (prior and measurement table)")
        if anchor.prior.shape != (n, n):
            raise PlannerConfigError("anchor.prior", f"must be ({n}, {n}) for this space")
        mats, depth_of, nxt = reachable_states(anchor, depth)
        offset = self.n_grid
        lam_top = np.linalg.eigvalsh(mats)[:, -1]
        below = lam_top < self.zero_tolerance                  # the zero rule of Pi_C
        glob = np.where(nxt >= 0, nxt + offset, -1)
        hit = nxt >= 0
        glob[hit & below[np.where(hit, nxt, 0)]] = 0
        return mats, depth_of, glob

    @property
    def size(self):
        """``N_C = 1 + N_A * sum |T_lambda|`` plus the exact states."""
        return len(self.matrices)

    def __len__(self):
        return self.size

    def index_of(self, lambda_index, alpha_index, direction_index):
        """State index of the grid parameters ``(i, j, k)`` (arrays broadcast)."""
        i = np.asarray(lambda_index)
        return (self.block_offsets[i] + np.asarray(alpha_index) * self.direction_counts[i]
                + np.asarray(direction_index))

    def project_many(self, sigmas, check=True):
        """Batched Pi_C of §III-A into the grid.

        For each ``Sigma``: ``lambda_max`` and its unit eigenvector ``u_max``
        (:func:`planner_core.smallsym.principal_eig`);
        ``lambda_max`` is rounded to the closest element of ``L u {0}`` in linear
        distance (zero state when ``lambda_max < min(L) / 2``); ``u' = argmax |<u,
        u_max>|`` over ``T_lambda'``; ``alpha'`` is the element of A closest (linear) to
        ``lambda_min / lambda_max``. If ``alpha' = 1`` the matrix ``lambda' I`` does not
        depend on ``u'`` and the canonical direction ``k = 0`` is used. ``rounding="log"``
        and ``"cover"`` change the rounding as described in the module docstring. Exact
        states are never returned here (they are reached through :attr:`exact_next`).

        Parameters
        ----------
        sigmas : array_like, shape ``(..., n, n)``
            Symmetric positive semi-definite matrices.
        check : bool
            Validate finiteness, symmetry and semi-definiteness.

        Returns
        -------
        ndarray of int, shape ``(...)``

        Raises
        ------
        MeasurementError
            Wrong shape, non-finite, non-symmetric or clearly indefinite input.
        """
        s = np.asarray(sigmas, dtype=float)
        if s.ndim < 2 or s.shape[-2:] != (self.n, self.n):
            raise MeasurementError(f"expected matrices of shape (..., {self.n}, {self.n}), got {s.shape}")
        batch = s.shape[:-2]
        s = s.reshape(-1, self.n, self.n)
        if check:
            if not np.all(np.isfinite(s)):
                raise MeasurementError("covariance to project is not finite")
            scale = np.maximum(np.abs(s).max(axis=(1, 2)), 1e-300)
            if np.any(np.abs(s - np.swapaxes(s, 1, 2)).max(axis=(1, 2)) > 1e-9 * scale):
                raise MeasurementError("covariance to project is not symmetric")
        comps = components(s)
        lam_max, lam_min, u_max = principal_eig_components(comps)
        if check and np.any(lam_min < -1e-9 * np.maximum(np.abs(lam_max), 1e-300)):
            raise MeasurementError("covariance to project is not positive semi-definite")
        return self._round(lam_max, lam_min, u_max, comps).reshape(batch)

    def project_components(self, comps):
        """Pi_C (into the grid) of symmetric matrices given as component arrays (no validation).

        Parameters
        ----------
        comps : tuple of ndarray, each ``(N,)``
            Upper-triangle components, see :func:`planner_core.smallsym.components`.

        Returns
        -------
        ndarray of int, shape ``(N,)``
        """
        return self._round(*principal_eig_components(comps), comps)

    def _round(self, lam_max, lam_min, u_max, comps):
        """The rounding steps of Pi_C from the principal eigen-pair and lambda_min."""
        out = np.zeros(len(lam_max), dtype=np.int64)
        level = np.searchsorted(self._lambda_cuts, lam_max, side="right")   # 0 = zero state
        level = np.minimum(level, len(self.lambdas))          # above max(L): the top level
        ratio = np.clip(lam_min / np.where(lam_max > 0, lam_max, 1.0), 0.0, 1.0)
        a_idx = np.searchsorted(self._alpha_cuts, ratio, side="right")
        cover = self.config.rounding == "cover"
        for i in range(len(self.lambdas)):
            sel = np.nonzero(level == i + 1)[0]
            if sel.size == 0:
                continue
            k = np.argmax(np.abs(u_max[sel] @ self.directions[i].T), axis=1)
            if cover:
                a_sel = self._cover_alpha(i, self.directions[i][k], tuple(c[sel] for c in comps))
            else:
                a_sel = a_idx[sel]
            isotropic = (a_sel == len(self.alphas) - 1) & (self.alphas[-1] == 1.0)
            k = np.where(isotropic, 0, k)
            out[sel] = self.block_offsets[i] + a_sel * self.direction_counts[i] + k
        return out

    def _cover_alpha(self, i, u, comps):
        """Smallest ratio index with ``f(lambda_i, alpha, u) >= Sigma`` (Loewner), per row."""
        lam = float(self.lambdas[i])
        n, m = self.n, len(u)
        tol = 1e-9 * lam
        pairs = [(a, b) for a in range(n) for b in range(a, n)]
        uu = [u[:, a] * u[:, b] for a, b in pairs]
        eye = [1.0 if a == b else 0.0 for a, b in pairs]
        best = np.full(m, len(self.alphas) - 1, dtype=np.int64)
        todo = np.ones(m, dtype=bool)
        for j in range(len(self.alphas) - 1):
            if not todo.any():
                break
            al = float(self.alphas[j])
            d = [lam * ((1.0 - al) * x + al * e) - c + tol * e for x, e, c in zip(uu, eye, comps)]
            ok = todo & _psd_components(d)
            best[ok] = j
            todo &= ~ok
        return best

    def project(self, sigma):
        """Pi_C of a single ``(n, n)`` matrix; returns the state index (int).

        The anchor's prior (when the space has exact states) is its own exact state.
        """
        s = np.asarray(sigma, dtype=float)
        if s.shape != (self.n, self.n):
            raise MeasurementError(f"expected a ({self.n}, {self.n}) matrix, got shape {s.shape}")
        if self.anchor is not None and np.allclose(s, self.anchor.prior, rtol=1e-12, atol=0.0):
            return self.n_grid
        return int(self.project_many(s[None])[0])


def _psd_components(d):
    """Whether symmetric matrices given as components are positive semi-definite (n <= 3)."""
    if len(d) == 3:
        a, b, c = d
        return (a >= 0) & (c >= 0) & (a * c - b * b >= 0)
    a, b, c, e, f, g = d            # [[a b c] [b e f] [c f g]]
    minors = (a * e - b * b >= 0) & (a * g - c * c >= 0) & (e * g - f * f >= 0)
    det = a * (e * g - f * f) - b * (b * g - f * c) + c * (b * f - e * c)
    return (a >= 0) & (e >= 0) & (g >= 0) & minors & (det >= 0)
