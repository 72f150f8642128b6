"""Table I of §VI-A scored by one rule for every policy, under a chosen measurement model.

:func:`planner_core.heuristics.compare` scores every policy on the local DP's own tables
(projected covariances, rule ``"model"``). This module scores the *pose sequences* of the
same policies by rules that do not depend on the DP's discretization:

``"exact"``
    eq. 3 with the exact KF covariance (planning ``Q`` at the prior mean, no projection):
    ``Σ_k γ^k [(1 - ρ) sqrt(tr(Σ_k - Σ_{k+1})) - ρ ψ_k]``. White noise by construction:
    a repeated view from one pose always reduces the covariance.
``"empirical"``
    eq. 3 with the Monte-Carlo mean-squared-error matrix ``M_k = E[e_k e_k^T]`` of the
    filter (``e_k = x̂_k - x``, ``runs`` KF runs with simulated measurements,
    :mod:`planner_core.stereo_sim`) in place of ``Σ_k``:
    ``Σ_k γ^k [(1 - ρ) sqrt(max(tr M_k - tr M_{k+1}, 0)) - ρ ψ_k]``, i.e. the reward of the
    uncertainty actually removed. With ``noise="gaussian"`` (the KF's own model)
    ``M_k ≈ Σ_k`` and the rule approaches ``"exact"``; with ``"quantized"`` a repeated view
    repeats the rounding error and removes little, which is what §VI-A describes.

Every policy starts from the same state (:func:`planner_core.heuristics.start_pose`, prior
``Σ_0``) and is scored over the same horizon ``H``: an observation is taken at every step
(the local DP's model), the optimal policy stays at its last pose once its rollout is
absorbed, and the heuristics follow their rules for all ``H`` steps.
"""
import logging
from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError
from .heuristics import HEURISTICS, circle_rule, closer_rule, horizon_cap, random_rule, start_pose, \
    static_rule
from .kalman import covariance_update
from .stereo_sim import NOISES, filter_errors

__all__ = ["RULES", "PolicyScore", "policy_paths", "exact_rewards", "empirical_rewards",
           "score_policies"]

logger = logging.getLogger(__name__)

RULES = ("exact", "empirical")


@dataclass(frozen=True)
class PolicyScore:
    """Discounted score of one policy (mean over seeds for ``random``).

    ``reward`` / ``reward_std`` over the seeds; ``info`` and ``travel`` are the discounted
    information and travel parts (``reward = info - travel``); ``distinct_poses`` is the
    mean number of distinct observation poses among the first ``K`` observations
    (``K`` = the optimal rollout's length).
    """

    name: str
    reward: float
    reward_std: float
    info: float
    travel: float
    distinct_poses: float


def policy_paths(solution, horizon, w0=None, n_seeds=20, seed=0):
    """Pose sequences ``(H + 1,)`` of the optimal policy and the Table I heuristics.

    Returns
    -------
    dict
        ``{"optimal": [poses], "closer": [poses], ..., "random": [poses of every seed]}``.
    """
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise PlannerConfigError("horizon", f"must be an integer >= 1, got {horizon!r}")
    w0 = start_pose(solution.pose_space) if w0 is None else int(w0)
    ro = solution.rollout(w0, max_steps=max(solution.k_bound, 1))
    opt = np.full(horizon + 1, ro.poses[-1], dtype=np.intp)
    m = min(len(ro.poses), horizon + 1)
    opt[:m] = ro.poses[:m]

    def follow(rule):
        w, out = w0, [w0]
        for t in range(horizon):
            w = int(rule(t, w))
            out.append(w)
        return np.array(out, dtype=np.intp)

    paths = {"optimal": [opt]}
    for name, make in (("closer", closer_rule), ("static", static_rule), ("circle", circle_rule)):
        paths[name] = [follow(make(solution))]
    paths["random"] = [follow(random_rule(solution, seed + i)) for i in range(n_seeds)]
    return paths


def _travel(solution, poses):
    return solution.distances[poses[:-1], poses[1:]]


def exact_rewards(solution, poses, prior_cov):
    """Per-step information gains ``sqrt(tr(Σ_k - Σ_{k+1}))`` of the exact KF, shape ``(H,)``."""
    sig = np.array(prior_cov, dtype=float)
    vis = np.ones(solution.pose_space.size, dtype=bool) if solution.visible is None \
        else solution.visible
    out = np.zeros(len(poses) - 1)
    for k, w in enumerate(poses[1:]):
        if not vis[w]:
            continue
        nxt = covariance_update(sig, solution.q[w])
        out[k] = np.sqrt(max(float(np.trace(sig) - np.trace(nxt)), 0.0))
        sig = nxt
    return out


def empirical_rewards(solution, poses, camera, pixel_cov, prior_cov, prior_mean, runs=200,
                      seed=0, noise="quantized", quantum_px=1.0):
    """Per-step gains ``sqrt(max(tr M_k - tr M_{k+1}, 0))`` of the filter's MSE, shape ``(H,)``.

    ``prior_cov`` ``(3, 3)`` is the prior of the truth; the filter runs in the solution's
    dimension (its planar block for n = 2).
    """
    cams = solution.pose_space.camera_positions()[np.asarray(poses[1:], dtype=np.intp)]
    n = solution.cov_space.n
    prior3 = np.asarray(prior_cov, dtype=float)
    if prior3.shape != (3, 3):
        raise PlannerConfigError("prior_cov", f"must be the (3, 3) prior, got {prior3.shape}")
    _, errs = filter_errors(camera, pixel_cov, np.asarray(prior_mean, dtype=float)[None],
                            prior3[None], cams, np.zeros(len(cams), dtype=np.intp), runs, seed,
                            noise, quantum_px, n=n, keep_errors=True)
    mse = np.mean(np.sum(errs[:, :, 0, :] ** 2, axis=2), axis=0)          # tr M_k, (H + 1,)
    return np.sqrt(np.maximum(mse[:-1] - mse[1:], 0.0))


def score_policies(problem, solution, rule="empirical", noise="quantized", horizon=None,
                   runs=200, seed=0, n_seeds=20, quantum_px=1.0, w0=None):
    """Score the optimal policy and the heuristics by one rule (module docstring).

    Parameters
    ----------
    problem : LocalProblem
        The problem ``solution`` was solved for (camera, pixel covariance, prior).
    solution : LocalSolution
    rule : {"exact", "empirical"}
    noise : {"pixel", "gaussian", "quantized"}
        Measurement model of ``"empirical"`` (ignored by ``"exact"``).
    horizon : int, optional
        Steps scored (default: ``γ^H <= 1e-3``).
    runs, seed : int
        Monte-Carlo runs and seed of ``"empirical"`` (the same for every policy).
    n_seeds : int
        Seeds of ``random``.
    quantum_px : float
    w0 : int, optional
        Start pose (default :func:`~planner_core.heuristics.start_pose`).

    Returns
    -------
    dict of PolicyScore
        Keys ``"optimal"`` and :data:`~planner_core.heuristics.HEURISTICS`.
    """
    if rule not in RULES:
        raise PlannerConfigError("rule", f"must be one of {RULES}, got {rule!r}")
    if noise not in NOISES:
        raise PlannerConfigError("noise", f"must be one of {NOISES}, got {noise!r}")
    h = horizon_cap(solution.gamma, 1e-3) if horizon is None else int(horizon)
    paths = policy_paths(solution, h, w0, n_seeds, seed)
    disc = solution.gamma ** np.arange(h)
    rho = solution.rho
    k_opt = max(1, int(solution.rollout(int(paths["optimal"][0][0]),
                                        max_steps=max(solution.k_bound, 1)).k))
    prior3 = np.eye(3) * 0.0
    n = solution.cov_space.n
    prior3[:n, :n] = problem.prior_cov
    if n == 2:
        prior3[2, 2] = problem.prior_cov[0, 0]
    out = {}
    for name in ("optimal",) + HEURISTICS:
        infos, travels, distinct = [], [], []
        for poses in paths[name]:
            if rule == "exact":
                gain = exact_rewards(solution, poses, problem.prior_cov)
            else:
                gain = empirical_rewards(solution, poses, problem.camera, problem.pixel_cov,
                                         prior3, problem.prior_mean, runs, seed, noise,
                                         quantum_px)
            infos.append(float(np.sum(disc * (1.0 - rho) * gain)))
            travels.append(float(np.sum(disc * rho * _travel(solution, poses))))
            distinct.append(len(np.unique(poses[1:k_opt + 1])))
        rewards = np.array(infos) - np.array(travels)
        out[name] = PolicyScore(name, float(rewards.mean()), float(rewards.std()),
                                float(np.mean(infos)), float(np.mean(travels)),
                                float(np.mean(distinct)))
    logger.info("Table I (%s, %s): %s", rule, noise, {k: round(v.reward, 4) for k, v in out.items()})
    return out
