"""Simulated stereo measurements and Monte-Carlo Kalman filtering for the §VI evaluations.

Measurement models (``noise``):

``"gaussian"``
    ``z = x + N(0, Q)`` with the planning covariance ``Q(x̂, p)`` (the KF's own model:
    white, unbiased, consistent).
``"pixel"``
    The truth is projected into the rectified pair (rig at ``p`` looking at the prior mean,
    the inverse of eq. 19), pixel noise ``N(0, P)`` is added and the point is triangulated
    with eq. 19: the nonlinear, slightly biased error of real stereo, still white.
``"quantized"``
    Appendix A's image-plane effects, which §VI-A says its simulations include ("a real
    model of stereo vision that is subject to the nonlinear effects of quantization on the
    image plane"): as ``"pixel"``, then every pixel coordinate is rounded to the pixel grid
    (``quantum_px`` = 1: integer pixel centres, ``x_img = x + c_x``) before triangulation.
    The rounding error depends on where the landmark falls on the grid, i.e. on the pose:
    repeated views from one pose repeat it (the KF, which assumes white noise, averages the
    pixel noise but not the rounding), while views from other poses round differently. At
    40 baselines a 1024 px, 70° rig sees a disparity of 18 px, so half a pixel of rounding
    is 1.1 baselines of depth against a depth standard deviation of 0.62 from ``P``: the
    "significant bias in the viewing direction" of §VI-A. The pixel noise dithers the
    rounding (``P`` has standard deviations of 0.36-0.53 px), so repeated views still
    average part of it away.
``"rounded"``
    The rounding alone, without pixel noise: a deterministic function of the pose and the
    true position (a noise-free simulated camera). A repeated view from one pose returns
    the same measurement and removes nothing.

Every model drops a measurement whose noisy pixels leave an image or whose disparity is
below ``camera.min_disparity_px`` (no detection), as the planning model does.
"""
import numpy as np

from .errors import PlannerConfigError
from .kalman import covariance_update, kalman_gain
from .stereo import look_at_rotation, measurement_covariance, planar_block, project, triangulate

__all__ = ["NOISES", "simulate", "filter_errors"]

NOISES = ("pixel", "gaussian", "quantized", "rounded")


def _check(noise, quantum_px):
    if noise not in NOISES:
        raise PlannerConfigError("noise", f"must be one of {NOISES}, got {noise!r}")
    if not (np.isfinite(quantum_px) and quantum_px > 0):
        raise PlannerConfigError("quantum_px", f"must be positive, got {quantum_px!r}")


def simulate(camera, pixel_cov, cam_pos, aim, truth, rng, noise="pixel", quantum_px=1.0):
    """Measurements of ``truth`` from one rig position, for a batch of runs.

    Parameters
    ----------
    camera : StereoCamera
    pixel_cov : ndarray, shape ``(3, 3)``
        Pixel covariance ``P``, px^2.
    cam_pos : array_like, shape ``(3,)``
        Rig origin (world frame).
    aim : array_like, shape ``(3,)``
        Point the rig looks at (the prior mean).
    truth : ndarray, shape ``(R, 3)``
        True landmark position of every run.
    rng : numpy.random.Generator
    noise : {"pixel", "gaussian", "quantized", "rounded"}
    quantum_px : float
        Pixel grid step of ``"quantized"`` and ``"rounded"``.

    Returns
    -------
    z : ndarray, shape ``(R, 3)``
        Triangulated (world-frame) measurements; rows with ``ok`` False are undefined.
    ok : ndarray of bool, shape ``(R,)``
        A measurement was obtained.
    """
    _check(noise, quantum_px)
    c = np.asarray(cam_pos, dtype=float)
    truth = np.asarray(truth, dtype=float)
    if noise == "gaussian":
        q, vis = measurement_covariance(camera, c, aim, pixel_cov)
        if not vis:
            return np.zeros_like(truth), np.zeros(len(truth), dtype=bool)
        z = truth + rng.standard_normal(truth.shape) @ np.linalg.cholesky(q).T
        return z, np.ones(len(truth), dtype=bool)
    rot = look_at_rotation(c, aim)
    p_rig = (truth - c) @ rot
    front = p_rig[:, 2] > 0
    safe = np.where(front[:, None], p_rig, np.array([0.0, 0.0, 1.0]))
    pix = project(safe, camera.focal_px, camera.baseline)
    if noise != "rounded":
        pix = pix + rng.standard_normal((len(truth), 3)) @ np.linalg.cholesky(pixel_cov).T
    if noise in ("quantized", "rounded"):
        off = np.array([camera.cx, camera.cx, camera.cy])
        pix = np.round((pix + off) / quantum_px) * quantum_px - off
    disp = pix[:, 0] - pix[:, 1]
    ok = front & camera.in_image(pix) & (disp >= camera.min_disparity_px)
    safe_pix = np.where(ok[:, None], pix, np.array([1.0, 0.0, 0.0]))
    z = triangulate(safe_pix, camera.focal_px, camera.baseline) @ rot.T + c
    return z, ok


def filter_errors(camera, pixel_cov, means, priors, cams, lms, runs=100, seed=0, noise="pixel",
                  quantum_px=1.0, n=None, keep_errors=False):
    """Monte-Carlo KF runs along an observation sequence over several landmarks.

    Truth ``x_i ~ N(x̂_i, Σ_i,0)``; every observation ``k`` of landmark ``lms[k]`` from rig
    position ``cams[k]`` is simulated with ``noise`` (:func:`simulate`) and fused by a KF
    that uses the planning ``Q(x̂_i, p_k)`` (planar block for ``n = 2``).

    Parameters
    ----------
    camera : StereoCamera
    pixel_cov : ndarray, shape ``(3, 3)``
    means : ndarray, shape ``(M, 3)``
        Prior means (the rig aims at them).
    priors : ndarray, shape ``(M, 3, 3)``
        Prior covariances (3-D; the truth is drawn in 3-D).
    cams : array_like, shape ``(K, 3)``
    lms : array_like of int, shape ``(K,)``
    runs, seed : int
    noise : str
    quantum_px : float
    n : int, optional
        Filter dimension, 2 (planar) or 3 (default 3).
    keep_errors : bool
        Also return the error vectors of every landmark after every observation.

    Returns
    -------
    summed : ndarray, shape ``(runs, K + 1)``
        ``Σ_i |x̂_i - x_i|`` after 0..K observations.
    errors : ndarray, shape ``(runs, K + 1, M, n)``
        Only with ``keep_errors``: ``x̂ - x`` of every landmark.
    """
    _check(noise, quantum_px)
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise PlannerConfigError("runs", f"must be an integer >= 1, got {runs!r}")
    n = 3 if n is None else int(n)
    means = np.asarray(means, dtype=float).reshape(-1, 3)
    priors = np.asarray(priors, dtype=float).reshape(-1, 3, 3)
    rng = np.random.default_rng(seed)
    truth = means[None] + np.einsum("mij,rmj->rmi", np.linalg.cholesky(priors),
                                    rng.standard_normal((runs,) + means.shape))
    est = np.repeat(means[None, :, :n], runs, axis=0)
    cov = np.repeat(priors[None, :, :n, :n], runs, axis=0)
    cams = np.asarray(cams, dtype=float).reshape(-1, 3)
    lms = np.asarray(lms, dtype=np.intp).reshape(-1)
    out = np.empty((runs, len(lms) + 1))
    errs = np.empty((runs, len(lms) + 1) + est.shape[1:]) if keep_errors else None
    out[:, 0] = np.linalg.norm(est - truth[..., :n], axis=2).sum(axis=1)
    if keep_errors:
        errs[:, 0] = est - truth[..., :n]
    for k, (c, i) in enumerate(zip(cams, lms)):
        q3, vis = measurement_covariance(camera, c, means[i], pixel_cov)
        if vis:
            q = planar_block(q3) if n == 2 else q3
            z, ok = simulate(camera, pixel_cov, c, means[i], truth[:, i], rng, noise, quantum_px)
            if ok.any():
                qb = np.broadcast_to(q, (int(ok.sum()), n, n))
                gain = kalman_gain(cov[ok, i], qb)
                est[ok, i] += np.einsum("rij,rj->ri", gain, z[ok, :n] - est[ok, i])
                cov[ok, i] = covariance_update(cov[ok, i], qb)
        out[:, k + 1] = np.linalg.norm(est - truth[..., :n], axis=2).sum(axis=1)
        if keep_errors:
            errs[:, k + 1] = est - truth[..., :n]
    return (out, errs) if keep_errors else out
