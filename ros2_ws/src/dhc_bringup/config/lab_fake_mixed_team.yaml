# The §VII lab experiment on fake hardware with a mixed team: r1 is an iRobot Create 2
# (create_driver on the fake world's simulated Create, Open Interface over a pty), r2 an
# iRobot Create 3 (create3_bridge to the fake world's fake Create 3, over ROS 2 topics
# under /r2/create3). Run: dhc-mission --team ros2_ws/src/dhc_bringup/config/lab_fake_mixed_team.yaml
name: lab-fake-mixed
scenario: vii-lab
use_fake_hardware: true
lifecycle_manager: true        # per robot: brings the base driver, then servo_driver up
parameters: [robot.yaml]
fake_world:
  seed: 1
robots:
  - name: r1
    base: create2
    start_pose: [-0.35, 0.95, -1.5708]
    parameters:
      triangulation_kf: {pixel_covariance: P_r1}
  - name: r2
    base: create3
    start_pose: [0.35, 0.95, -1.5708]
    parameters:
      triangulation_kf: {pixel_covariance: P_r2}
