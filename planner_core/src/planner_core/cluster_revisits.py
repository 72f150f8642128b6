"""Evidence for the cluster DP's action set: an upper bound on what revisits could gain.

The paper's cluster DP (§IV, eq. 11) offers a switch to *every* other landmark ``ℓ ≠ i``; a
switch to a landmark already left (``v_ℓ = 0``) earns no sensing reward there (R_C), only
``-ρψ`` for the travel and for any local steps taken. :mod:`planner_core.cluster_dp` offers
switches to unvisited landmarks only. A detour through visited landmarks can still matter in
principle, because a switch lands on the entry point of ``ℓ*`` *nearest to where the robot
is*: a detour could end at a different, better entry point of the next unvisited landmark.

:class:`RelaxedClusterDP` removes that restriction instead: a switch may go to *any* entry
point ``j'`` of any unvisited landmark for ``-ρ |x - e_j'|``. Its value bounds every policy
of the paper's action set from above (paper objective): a detour that reaches ``e*`` after
``m >= 1`` steps has travelled at least ``|x - e*|`` (triangle inequality), its travel is
discounted by at least ``γ^{m-1}`` and the value it reaches by ``γ^m``, so it is worth at
most ``γ^{m-1} (γ V(e*) - ρ |x - e*|) <= max(0, γ V(e*) - ρ |x - e*|)``, and both the
relaxed switch and stopping (value ``>= 0``) are available there. Hence

    V_ours <= V_paper's action set <= V_relaxed,

and :func:`revisit_gap` reports ``V_relaxed - V_ours`` from every entry point: where it is 0
the restriction is lossless for that instance; otherwise it bounds the loss.
"""
from dataclasses import dataclass

import numpy as np

from .cluster_dp import ClusterDP, build_cluster_model
from .errors import PlannerConfigError

__all__ = ["RelaxedClusterDP", "RevisitGap", "revisit_gap"]


class RelaxedClusterDP(ClusterDP):
    """Cluster DP whose switches may go to any entry point of an unvisited landmark."""

    def __init__(self, model):
        if model.running:
            raise PlannerConfigError("model", "the revisit bound is stated for the paper's "
                                              "objective only")
        m = model.n_landmarks
        self._dist = {}
        for i in range(m):
            p = model.positions[i][model.visited[i]]
            for ell in range(m):
                if ell != i:
                    e = model.positions[ell][model.entry_poses[ell]]
                    self._dist[i, ell] = np.linalg.norm(p[:, None, :] - e[None, :, :], axis=2)
        super().__init__(model)

    def _switch_values(self, prev_masks, i, want_arg=True):
        md = self.model
        best = np.full((prev_masks.size, md.visited[i].size), -np.inf)
        for ell in range(md.n_landmarks):
            if ell == i:
                continue
            n_e = md.entry_poses[ell].size
            v = md.gamma * self.entry_values[prev_masks, ell, :n_e]          # (n, E)
            cand = v[:, None, :] - md.rho * self._dist[i, ell][None, :, :]    # (n, U, E)
            np.maximum(best, cand.max(axis=2), out=best)
        return best, None


@dataclass(frozen=True)
class RevisitGap:
    """``V_relaxed - V_ours`` at the full mask from every switchable entry point.

    Attributes
    ----------
    ours, relaxed : ndarray, shape ``(E,)``
        Values from every (landmark, entry) start, concatenated over landmarks.
    max_gap : float
    max_relative_gap : float
        ``max (V_relaxed - V_ours) / max(|V_ours|, 1e-12)``.
    """

    ours: np.ndarray
    relaxed: np.ndarray
    max_gap: float
    max_relative_gap: float


def revisit_gap(local_solutions, rho, gamma):
    """Compare the cluster DP with its relaxation (module docstring) on one cluster."""
    model = build_cluster_model(local_solutions, rho, gamma)
    ours, relaxed = ClusterDP(model), RelaxedClusterDP(model)
    full = (1 << model.n_landmarks) - 1
    a, b = [], []
    for i in range(model.n_landmarks):
        n_e = model.entry_poses[i].size
        a.append(ours.entry_values[full, i, :n_e])
        b.append(relaxed.entry_values[full, i, :n_e])
    a, b = np.concatenate(a), np.concatenate(b)
    gap = b - a
    rel = gap / np.maximum(np.abs(a), 1e-12)
    return RevisitGap(a, b, float(gap.max()), float(rel.max()))
