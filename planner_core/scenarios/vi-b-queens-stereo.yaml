# §VI-B of Freundlich, Zhang & Zavlanos, beyond the paper: the same eight statues, shells,
# sensor, prior, rho and gamma as vi-b-queens.yaml (see that file for the coordinates and
# for the reading of the paper's "gain 0.999" as rho = 0.001), with two documented options
# of planner_core that are not in the paper:
# * covariance space (planner_core.covariance_space): exact_depth 1 adds the 177 exact
#   one-view posteriors of the prior (a stereo view at 20-40 m leaves a cigar with
#   eigenvalue ratios 1e-4..3e-3 and two different minor variances, which no grid of
#   eqs. 5-8 of a tractable size holds to a factor 2); rounding cover projects every other
#   posterior to the smallest covering grid state, so the DP is never optimistic and its
#   zero state certifies lambda_max < min(L) / 2 = 2.8e-4 m^2 for the exact filter too.
#   The grid is the paper's §VI-A one (N_L 6, N_A 3, N_T 98 at every level).
# * objective running (planner_core.local_dp): every step costs (1 - rho) sqrt(tr) of the
#   uncertainty left in every statue of the cluster, instead of eq. 3's square root of the
#   trace *reduction*, which pays more for a reduction split over more views
#   (sqrt(a) + sqrt(b) > sqrt(a + b)): with a faithful belief eq. 3 makes the DP take
#   more views, not fewer.
# * residual_weight 3 (planner_core.local_dp): the step that completes a statue costs 4x the
#   uncertainty it leaves. With 0 the zero state forgives the residual after one step, and
#   the DP saves travel with second views that leave sqrt(tr) 0.019-0.020 m where the best
#   pair leaves 0.016 m (final summed error 0.177 m against RVI's 0.172 m); with 3 it takes
#   the better pairs for 7 % more travel (0.149 m, the same 16 observations). See
#   planner_core/docs/belief-and-baselines.md for the sweep.
format: 1
name: vi-b-queens-stereo
description: >-
  Paper §VI-B beyond the paper: the vi-b-queens statues with a covariance space that holds
  stereo cigars (exact first-view states, covering rounding) and the running-cost objective
  with a residual weight.
units: m
default_template: shells
templates:
  shells:
    kind: hemispherical_shells
    n_views: 177
    radii: {start: 20, stop: 40, num: 6}
    seed: 0
landmarks:
  - {id: 0, name: Marie de Medicis,    color: "#1f77b4", mean: [-82.0,  62.0, 2.5], covariance: 1.0}
  - {id: 1, name: Anne d'Autriche,     color: "#ff7f0e", mean: [-88.0,  18.0, 2.5], covariance: 1.0}
  - {id: 2, name: Blanche de Castille, color: "#2ca02c", mean: [-76.0, -34.0, 2.5], covariance: 1.0}
  - {id: 3, name: Anne de Bretagne,    color: "#d62728", mean: [-42.0, -74.0, 2.5], covariance: 1.0}
  - {id: 4, name: Marie Stuart,        color: "#9467bd", mean: [ 42.0, -74.0, 2.5], covariance: 1.0}
  - {id: 5, name: Valentine de Milan,  color: "#8c564b", mean: [ 76.0, -34.0, 2.5], covariance: 1.0}
  - {id: 6, name: Mathilde de Flandre, color: "#e377c2", mean: [ 88.0,  18.0, 2.5], covariance: 1.0}
  - {id: 7, name: Sainte Genevieve,    color: "#7f7f7f", mean: [ 82.0,  62.0, 2.5], covariance: 1.0}
sensor:
  camera: {width: 1024, height: 1024, fov_deg: 70, baseline: 1.0, min_disparity_px: 0.5}
  pixel_cov: P_r1
covariance: {n_l: 6, n_a: 3, n_t: 98, kappa_l: 9, kappa_a: 3, lambda_max: 1.0, seed: 0,
             direction_rule: uniform, rounding: cover, exact_depth: 1}
dp:
  rho: 0.001
  gamma: 0.999
  tolerance: 1.0e-9
  objective: running
  residual_weight: 3
clustering:
  max_size: 9
team:
  step_length: 1.0
  robots:
    - {id: r1, start: [0.0, -130.0, 0.0]}
outlines:
  - name: Grand Bassin (octagon)
    closed: true
    # regular octagon, circumradius 25 m, flat sides facing the axes
    points: [[25.0, 0.0], [17.68, 17.68], [0.0, 25.0], [-17.68, 17.68], [-25.0, 0.0],
             [-17.68, -17.68], [0.0, -25.0], [17.68, -17.68]]
  - name: Palais du Luxembourg
    closed: true
    points: [[-60.0, 150.0], [60.0, 150.0], [60.0, 240.0], [-60.0, 240.0]]
  - name: terraces (balustrade line)
    closed: false
    points: [[-95.0, 110.0], [-95.0, 0.0], [-67.2, -67.2], [0.0, -95.0], [67.2, -67.2],
             [95.0, 0.0], [95.0, 110.0]]
