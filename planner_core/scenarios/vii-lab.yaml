# §VII of Freundlich, Zhang & Zavlanos: two iRobot Create robots (r1, r2) with pan-servo
# stereo rigs localize eight coloured ping-pong balls (40 mm) in the lab.
#
# Paper values: polar-grid local workspaces of three kinds (section / semicircle / full
# circle), radii 30..50 cm at five equally spaced radii, 15 degree increments; N_L = 10,
# N_A = 3, kappa_L = 10, kappa_A = 7, N_T = twice the number of viewing angles of each
# workspace, rho = 0.01, gamma = 0.9; 54 x 43 effective resolution (Flea3 1280 x 1024
# downsampled by 24); pixel covariances P_r1, P_r2 of Appendix A.
#
# Our choices (the paper does not give them):
# * Square: 2.2 m x 2.2 m, origin at its centre, x to the right, y up, z up (the paper
#   says "about 2 m"). With r_max = 0.5 m, a full circle at the centre, 90 degree sections
#   in the four corners facing the centre and semicircles at three edge midpoints facing
#   inwards fit without overlapping only if the square is at least ~2.1 m wide; at 2.2 m
#   the workspaces are at least 5 cm apart, every pose lies inside the square, and every
#   pose is at least 0.30 m from every ball (tested in tests/unit/test_scenario.py).
#   The top edge midpoint is left free for the robots' start positions.
# * Balls on 0.20 m posts (centre height 0.20 m); rig optical centre 0.30 m above the
#   floor (Create + servo + rig).
# * Prior: beta = 0.01 m^2 (sd 10 cm per axis) around hand-measured positions.
# * Camera: focal length 52.1 px at the 54 x 43 resolution (an assumed 6 mm lens on the
#   Flea3's 4.8 um pixels: 6 mm / 4.8 um = 1250 px at full resolution, / 24), i.e. a
#   horizontal field of view of about 55 degrees; baseline 0.12 m (assumed).
# * Planning pixel covariance: P_r2 for both robots (the larger of the two, hence
#   conservative: one bundle serves both robots); each robot's own P is recorded in the
#   team section for its on-line filter.
# * Ball colours are the detector's colour names (dhc_hardware.vision.colors: red, orange,
#   yellow, green, cyan, blue, purple, magenta), which the fake world renders and the
#   robots' detectors look for.
# * Clustering: max_size 5, i.e. bisection of the 8 balls into two clusters of 4 (the
#   paper's Fig. 9: "localizing four targets each"); max_size 9 would give one cluster.
format: 1
name: vii-lab
description: >-
  Paper §VII lab experiment: 2 robots, 8 ping-pong balls in a 2.2 m square, section /
  semicircle / circle polar-grid workspaces (r 0.30-0.50 m, 5 radii, 15 deg).
units: m
templates:
  circle:     {kind: polar_grid, shape: circle,     r_min: 0.30, r_max: 0.50, n_radii: 5,
               step_deg: 15, heading: 0, camera_height: 0.30}
  semicircle: {kind: polar_grid, shape: semicircle, r_min: 0.30, r_max: 0.50, n_radii: 5,
               step_deg: 15, heading: 0, camera_height: 0.30}
  section:    {kind: polar_grid, shape: section,    r_min: 0.30, r_max: 0.50, n_radii: 5,
               step_deg: 15, section_deg: 90, heading: 0, camera_height: 0.30}
landmarks:
  - {id: 0, name: red,    color: red, mean: [ 0.00,  0.00, 0.20], covariance: 0.01, template: circle}
  - {id: 1, name: orange, color: orange, mean: [-1.05, -1.05, 0.20], covariance: 0.01, template: section, heading: 45}
  - {id: 2, name: yellow, color: yellow, mean: [ 1.05, -1.05, 0.20], covariance: 0.01, template: section, heading: 135}
  - {id: 3, name: green,  color: green, mean: [ 1.05,  1.05, 0.20], covariance: 0.01, template: section, heading: 225}
  - {id: 4, name: blue,   color: blue, mean: [-1.05,  1.05, 0.20], covariance: 0.01, template: section, heading: 315}
  - {id: 5, name: purple, color: purple, mean: [-1.05,  0.00, 0.20], covariance: 0.01, template: semicircle, heading: 0}
  - {id: 6, name: magenta, color: magenta, mean: [ 1.05,  0.00, 0.20], covariance: 0.01, template: semicircle, heading: 180}
  - {id: 7, name: cyan,   color: cyan, mean: [ 0.00, -1.05, 0.20], covariance: 0.01, template: semicircle, heading: 90}
sensor:
  camera: {width: 54, height: 43, focal_px: 52.1, baseline: 0.12, min_disparity_px: 0.5}
  pixel_cov: P_r2
covariance:
  n_l: 10
  n_a: 3
  n_t: twice_viewing_angles
  kappa_l: 10
  kappa_a: 7
  lambda_max: auto
  seed: 0
dp:
  rho: 0.01
  gamma: 0.9
  tolerance: 1.0e-9
clustering:
  max_size: 5
team:
  comm_range: 10.0
  step_length: 0.05
  robots:
    - {id: r1, start: [-0.35, 0.95], pixel_cov: P_r1}
    - {id: r2, start: [ 0.35, 0.95], pixel_cov: P_r2}
outlines:
  - name: lab square
    closed: true
    points: [[-1.1, -1.1], [1.1, -1.1], [1.1, 1.1], [-1.1, 1.1]]
layout:                        # checked at load (planner_core.layout)
  room: lab square
  clearance: 0.30              # the workspaces' inner radius
  robot_radius: 0.17           # iRobot Create
