"""dhc_ros_util.run_node's executor keeps a node's timers and subscriptions running together.

The node is fake_create3 (a real node process): a 20 Hz odom timer and a best-effort
cmd_vel subscription in the node's default callback group. Driven at 20 Hz from here, it
must publish odom without a gap that the Create 3 bridge takes for a feedback loss
(``feedback_timeout_s`` 0.5 s), and execute the commands (the fake robot stops on its own
0.5 s cmd_vel timeout when they are lost). On rclpy's MultiThreadedExecutor (the earlier
default of ``run_node``) this failed: odom gaps of up to 2.4 s and two thirds of the
commands never executed, which made the bridge tests fail with "no feedback".
"""
import time

from rosutil import spin_until

DRIVE_S = 8.0
FEEDBACK_TIMEOUT_S = 0.5     # create3_bridge's feedback_timeout_s default


def test_a_driven_node_keeps_its_timer_rate_and_executes_every_command(ros, start_node, tmp_path):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    robot = start_node("dhc_fake_world", "fake_create3", "/r1", {"start_pose": "[0.0, 0.0, 0.0]"}, tmp_path)
    best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    odom = []
    ros.create_subscription(Odometry, "/r1/create3/odom", lambda m: odom.append(
        (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.twist.twist.linear.x)), best_effort)
    pub = ros.create_publisher(Twist, "/r1/create3/cmd_vel", best_effort)
    assert spin_until(ros, lambda: odom and pub.get_subscription_count() > 0, 60), robot.log()

    def command():
        t = Twist()
        t.linear.x = 0.2
        pub.publish(t)
    ros.create_timer(0.05, command)
    assert spin_until(ros, lambda: odom[-1][1] > 0.19, 30), robot.log()     # the path is up, the ramp done
    n0 = len(odom)
    spin_until(ros, lambda: False, DRIVE_S)       # drive (publishing from the timer) for DRIVE_S
    driven = odom[n0:]
    stamps = [s for s, _ in driven]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert len(driven) >= 0.5 * 20 * DRIVE_S, (len(driven), robot.log())
    assert max(gaps) < FEEDBACK_TIMEOUT_S, (max(gaps), sorted(gaps)[-5:])
    slow = [v for _, v in driven if v < 0.19]
    assert not slow, f"{len(slow)} of {len(driven)} odom messages below 0.19 m/s: commands not executed"
    assert robot.alive()
