# Parameters shared by every robot of the lab team, as a ROS 2 params file: '/**/<node>'
# matches that node in every robot namespace, so this file also works on its own
# (ros2 run ... --ros-args --params-file robot.yaml). Team files list it under
# 'parameters'; per-robot overrides go into the team file. Every parameter is documented,
# with its unit and range, in the node package's config/<node>.yaml and README.
#
# The camera and mount below must match the sensor of the scenario the bundle was
# planned with (planner_core/scenarios/vii-lab.yaml): 1280x1024 Flea3 images
# downsampled by 24 to 54x43, focal length 1250.4 px native = 52.1 px downsampled
# (horizontal field of view 2 atan(640 / 1250.4) = 54.18 deg), 0.12 m baseline, rig 0.30 m high.
/**/stereo_driver:
  ros__parameters:
    downsample: 24
    ideal_width: 1280
    ideal_height: 1024
    ideal_fov_deg: 54.18
    ideal_baseline_m: 0.12
    mount_height_m: 0.30
    mount_tilt_rad: 0.2              # 11.5 deg down: balls 0.1 m below the rig at 0.3-0.5 m
/**/triangulation_kf:
  ros__parameters:
    downsample: 24
    ideal_width: 1280
    ideal_height: 1024
    ideal_fov_deg: 54.18
    ideal_baseline_m: 0.12
    mount_height_m: 0.30
    mount_tilt_rad: 0.2
    max_range_m: 1.0
/**/navigator:
  ros__parameters:
    max_speed_mps: 0.25
    position_tolerance_m: 0.03
    landmark_radius_m: 0.03          # ball (20 mm radius) on a thin post
    repulsion_distance_m: 0.06       # the workspaces' inner ring is 0.30 m from the ball
/**/create_driver:
  ros__parameters:
    max_speed_mps: 0.3
/**/create3_bridge:                    # robots with base: create3 (Create 3 / TurtleBot 4)
  ros__parameters:
    max_speed_mps: 0.3               # the Create 3 itself stops at 0.306
/**/servo_driver:
  ros__parameters:
    profile_velocity_rad_s: 3.0
