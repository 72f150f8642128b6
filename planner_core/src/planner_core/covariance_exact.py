"""Exact reachable covariances of the first observations (``exact_depth`` of the covariance space).

From the prior ``Σ_0`` a local DP can reach, with at most ``D`` observations from the poses
of its local space, only the posteriors ``(Σ_0^-1 + Σ_{w ∈ S} Q_w^-1)^-1`` for multisets
``S`` of at most ``D`` visible poses (the KF update in information form is additive, so the
order does not matter). :func:`reachable_states` enumerates them for ``D <= 2`` and the
exact transitions between them; :class:`planner_core.covariance_space.CovarianceSpace`
appends them to its grid as *exact* states.

Sizes: ``1 + V`` states for ``D = 1`` and ``1 + V + V (V + 1) / 2`` for ``D = 2`` (``V``
visible poses; 177 shell views: 178 and 15,931).
"""
from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError
from .smallsym import components, from_components, inverse_components

__all__ = ["Anchor", "reachable_states"]


@dataclass(frozen=True, eq=False)
class Anchor:
    """What the exact states are computed from.

    Parameters
    ----------
    prior : ndarray, shape ``(n, n)``
        Prior covariance ``Σ_0`` (SPD).
    q : ndarray, shape ``(N_W, n, n)``
        Planning measurement covariance from every pose (NaN where not visible).
    visible : ndarray of bool, shape ``(N_W,)``
    """

    prior: np.ndarray
    q: np.ndarray
    visible: np.ndarray

    def __post_init__(self):
        p = np.asarray(self.prior, dtype=float)
        q = np.asarray(self.q, dtype=float)
        v = np.asarray(self.visible, dtype=bool)
        n = p.shape[0] if p.ndim == 2 else 0
        if p.shape != (n, n) or n not in (2, 3) or not np.all(np.isfinite(p)):
            raise PlannerConfigError("anchor.prior", f"must be a finite (n, n) matrix, n = 2 or 3, "
                                                     f"got shape {p.shape}")
        try:
            np.linalg.cholesky(0.5 * (p + p.T))
        except np.linalg.LinAlgError:
            raise PlannerConfigError("anchor.prior", "must be positive definite") from None
        if q.ndim != 3 or q.shape[1:] != (n, n) or v.shape != (q.shape[0],):
            raise PlannerConfigError("anchor.q", f"must be (N_W, {n}, {n}) with a (N_W,) visible "
                                                 f"mask, got {q.shape} and {v.shape}")
        if not np.all(np.isfinite(q[v])):
            raise PlannerConfigError("anchor.q", "must be finite where visible")
        object.__setattr__(self, "prior", 0.5 * (p + p.T))
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "visible", v)


def reachable_states(anchor, depth):
    """Posteriors of ``Σ_0`` after every multiset of at most ``depth`` visible poses.

    Parameters
    ----------
    anchor : Anchor
    depth : int
        0, 1 or 2.

    Returns
    -------
    matrices : ndarray, shape ``(K, n, n)``
        ``matrices[0] = Σ_0``; then the ``V`` one-view posteriors in pose order; then the
        two-view posteriors of the pairs ``a <= b`` (ranks among the visible poses) in
        lexicographic order.
    depth_of : ndarray of int, shape ``(K,)``
    next_state : ndarray of int, shape ``(K, N_W)``
        Exact successor (index into ``matrices``) of every state observed from every pose:
        the state itself where the pose is not visible, ``-1`` from depth-``depth`` states
        (no exact successor; the caller rounds).
    """
    if depth not in (0, 1, 2):
        raise PlannerConfigError("covariance.exact_depth", f"must be 0, 1 or 2, got {depth!r}")
    n_w = anchor.q.shape[0]
    vis = np.flatnonzero(anchor.visible)
    v = vis.size
    info0 = components(np.linalg.inv(anchor.prior)[None])
    q_inv = components(np.linalg.inv(anchor.q[vis])) if v else tuple(np.zeros(0) for _ in info0)
    mats = [anchor.prior[None]]
    depth_of = [np.zeros(1, dtype=np.intp)]
    if depth >= 1 and v:
        info1 = tuple(a + b for a, b in zip(info0, q_inv))
        mats.append(from_components(inverse_components(info1)))
        depth_of.append(np.ones(v, dtype=np.intp))
    if depth >= 2 and v:
        a, b = np.triu_indices(v)
        info2 = tuple(x + y[a] + y[b] for x, y in zip(info0, q_inv))
        mats.append(from_components(inverse_components(info2)))
        depth_of.append(np.full(a.size, 2, dtype=np.intp))
    matrices = np.concatenate(mats)
    matrices = 0.5 * (matrices + np.swapaxes(matrices, 1, 2))
    depth_of = np.concatenate(depth_of)
    k = len(matrices)
    nxt = np.full((k, n_w), -1, dtype=np.intp)
    invisible = ~anchor.visible
    nxt[:, invisible] = np.arange(k)[:, None]
    if depth >= 1:
        nxt[0, vis] = 1 + np.arange(v)
    if depth >= 2 and v:
        pair = np.full((v, v), -1, dtype=np.intp)
        a, b = np.triu_indices(v)
        pair[a, b] = pair[b, a] = 1 + v + np.arange(a.size)
        nxt[1:1 + v, vis] = pair
    return matrices, depth_of, nxt
