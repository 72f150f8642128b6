"""create_driver and servo_driver nodes over real DDS against the pty simulators."""
import math
import time

import pytest

from rosutil import NodeProcess, get_parameter, set_parameter, spin_until


@pytest.fixture
def create_setup(ros, tmp_path):
    from dhc_hardware.create.simulator import CreateSimulator
    from dhc_interfaces.msg import CreateHazards
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    sim = CreateSimulator(link_path=str(tmp_path / "create"), seed=3)
    sim.start()
    proc = NodeProcess("dhc_create_driver", "create_driver", "/r1",
                       {"port": str(tmp_path / "create"), "max_speed_mps": 0.3}, tmp_path)
    state = {"odom": [], "hazards": []}
    ros.create_subscription(Odometry, "/r1/odom", state["odom"].append, 10)
    ros.create_subscription(CreateHazards, "/r1/hazards", state["hazards"].append, 10)
    pub = ros.create_publisher(Twist, "/r1/cmd_vel", 10)

    def drive(v, w, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            t = Twist()
            t.linear.x, t.angular.z = float(v), float(w)
            pub.publish(t)
            spin_until(ros, lambda: False, 0.05)

    assert spin_until(ros, lambda: state["hazards"] and state["hazards"][-1].oi_mode == 2, 20), proc.log()
    yield sim, proc, state, drive
    proc.stop()
    sim.stop()


def test_odometry_follows_the_simulated_robot(create_setup):
    sim, proc, state, drive = create_setup
    drive(0.2, 0.0, 2.0)
    drive(0.0, 0.0, 0.5)
    x_true = sim.pose()[0]
    assert x_true > 0.25
    assert state["odom"][-1].pose.pose.position.x == pytest.approx(x_true, abs=0.01)


def test_out_of_range_cmd_vel_is_clamped(create_setup):
    sim, proc, state, drive = create_setup
    drive(5.0, 0.0, 0.5)
    left, right = sim.requested_wheel_speeds_mm_s()
    assert left == right == 300                      # max_speed_mps = 0.3
    assert "clamped" in proc.log()


def test_deadman_stops_the_wheels_when_cmd_vel_goes_silent(create_setup):
    sim, proc, state, drive = create_setup
    drive(0.2, 0.0, 0.5)
    assert sim.requested_wheel_speeds_mm_s() == (200, 200)
    silent = time.monotonic()
    deadline = silent + 10.0                        # the deadman's timing is a bench matter
    while sim.requested_wheel_speeds_mm_s() != (0, 0) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert sim.requested_wheel_speeds_mm_s() == (0, 0)



def test_runtime_speed_limit_is_re_applied_and_read_only_sets_are_refused(create_setup, ros):
    """A speed-limit set through SetParameters reaches the running driver (the simulated
    Create's requested wheel speeds follow it); the port is read-only."""
    sim, proc, state, drive = create_setup
    result = set_parameter(ros, "/r1/create_driver", "max_speed_mps", 0.1)
    assert result.successful, result.reason
    seen = set()
    deadline = time.monotonic() + 10.0          # drive until commanded (a loaded machine may trip the deadman)
    while (100, 100) not in seen and time.monotonic() < deadline:
        drive(5.0, 0.0, 0.1)
        seen.add(sim.requested_wheel_speeds_mm_s())
    assert (100, 100) in seen and seen <= {(0, 0), (100, 100)}, seen   # was 300 (max_speed_mps 0.3)
    result = set_parameter(ros, "/r1/create_driver", "port", "/dev/null")
    assert not result.successful and "read-only" in result.reason
    result = set_parameter(ros, "/r1/create_driver", "max_wheel_speed_mm_s", 501)
    assert not result.successful and "out of range" in result.reason
    assert get_parameter(ros, "/r1/create_driver", "max_speed_mps") == 0.1
    assert proc.alive()


def test_stamped_cmd_vel_drives_and_the_deadman_still_stops(ros, tmp_path):
    """enable_stamped_cmd_vel: TwistStamped on cmd_vel drives the Create; silence stops it."""
    from dhc_hardware.create.simulator import CreateSimulator
    from dhc_interfaces.msg import CreateHazards
    from geometry_msgs.msg import TwistStamped
    sim = CreateSimulator(link_path=str(tmp_path / "create"), seed=3)
    sim.start()
    proc = NodeProcess("dhc_create_driver", "create_driver", "/r1",
                       {"port": str(tmp_path / "create"), "enable_stamped_cmd_vel": True}, tmp_path)
    try:
        hazards = []
        ros.create_subscription(CreateHazards, "/r1/hazards", hazards.append, 10)
        pub = ros.create_publisher(TwistStamped, "/r1/cmd_vel", 10)
        assert spin_until(ros, lambda: hazards and hazards[-1].oi_mode == 2 and pub.get_subscription_count(), 20), \
            proc.log()
        end = time.monotonic() + 10.0
        while time.monotonic() < end and sim.requested_wheel_speeds_mm_s() != (200, 200):
            t = TwistStamped()
            t.header.stamp = ros.get_clock().now().to_msg()
            t.twist.linear.x = 0.2
            pub.publish(t)
            spin_until(ros, lambda: False, 0.05)
        assert sim.requested_wheel_speeds_mm_s() == (200, 200), proc.log()
        deadline = time.monotonic() + 10.0
        while sim.requested_wheel_speeds_mm_s() != (0, 0) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sim.requested_wheel_speeds_mm_s() == (0, 0)
    finally:
        proc.stop()
        sim.stop()

def test_wheel_drop_stops_robot_and_is_reported(create_setup, ros):
    sim, proc, state, drive = create_setup
    drive(0.2, 0.0, 0.5)
    sim.set_wheel_drop(True)
    assert spin_until(ros, lambda: state["hazards"][-1].oi_mode == 1, 5)
    h = state["hazards"][-1]
    assert h.wheel_drop_left and h.wheel_drop_right and "wheel" in h.stop_reason
    drive(0.2, 0.0, 0.5)                             # refused while Passive
    assert sim.wheel_speeds_mm_s() == (0, 0)
    assert proc.alive()


def test_garbage_burst_on_the_serial_line_is_survived(create_setup, ros):
    sim, proc, state, drive = create_setup
    sim.inject_garbage(2000)
    n0 = len(state["odom"])
    drive(0.2, 0.0, 1.0)
    assert proc.alive()
    assert spin_until(ros, lambda: len(state["odom"]) > n0 + 10, 10)    # odom keeps flowing (20 Hz)
    assert state["hazards"][-1].oi_mode == 2
    assert sim.pose()[0] > 0.1


def test_servo_node_reaches_goal_and_rejects_nan(ros, tmp_path):
    from dhc_hardware.servo.simulator import ServoSimulator
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    sim = ServoSimulator(link_path=str(tmp_path / "servo"))
    sim.start()
    proc = NodeProcess("dhc_servo_driver", "servo_driver", "/r1", {"port": str(tmp_path / "servo")}, tmp_path)
    try:
        js = []
        ros.create_subscription(JointState, "/r1/joint_states", js.append, 10)
        pub = ros.create_publisher(Float64, "/r1/pan/command", 10)
        assert spin_until(ros, lambda: len(js) > 0, 20), proc.log()
        pub.publish(Float64(data=1.2))
        assert spin_until(ros, lambda: abs(js[-1].position[0] - 1.2) < 0.002, 10)
        assert sim.angle() == pytest.approx(1.2, abs=0.002)
        pub.publish(Float64(data=math.nan))
        pub.publish(Float64(data=4.0))               # beyond +-pi
        spin_until(ros, lambda: False, 1.0)
        assert proc.alive()
        assert sim.angle() == pytest.approx(1.2, abs=0.002)
        assert proc.log().count("rejected") >= 2
    finally:
        proc.stop()
        sim.stop()


def test_link_cut_mid_command_ends_with_the_robot_stopped(create_setup, ros):
    """The cable dies in the middle of a Drive Direct while the robot drives at
    (-500, 200) mm/s; the half-received command waits in the robot's OI. After the
    reconnect the robot must be stopped and the driver in Safe with the stop confirmed."""
    sim, proc, state, drive = create_setup
    drive(-0.15, -2.98, 0.3)  # max_speed_mps 0.3: wheels (L, R) = (200, -500) mm/s
    assert sim.requested_wheel_speeds_mm_s() == (200, -500)
    sim.cut_link(3, opcode=145, replug_after_s=0.3)
    end = time.monotonic() + 2.0
    while sim.is_plugged and time.monotonic() < end:
        drive(-0.15, -2.98, 0.05)
    assert not sim.is_plugged and len(sim.pending_command()) == 3
    n = len(state["hazards"])
    assert spin_until(ros, lambda: len(state["hazards"]) > n and sim.pending_command() == b""
                      and state["hazards"][-1].oi_mode == 2 and state["hazards"][-1].stop_reason == "", 10), \
        proc.log()
    spin_until(ros, lambda: False, 0.5)       # nobody commands: the robot must stay stopped
    assert sim.wheel_speeds_mm_s() == (0.0, 0.0) and sim.requested_wheel_speeds_mm_s() == (0, 0)
    drive(0.2, 0.0, 0.3)
    assert sim.requested_wheel_speeds_mm_s() == (200, 200)
    assert proc.alive()


def test_servo_node_recovers_from_brown_out_and_adapter_replug(ros, tmp_path):
    from dhc_hardware.servo import control_table as ct
    from dhc_hardware.servo.simulator import ServoSimulator
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    sim = ServoSimulator(link_path=str(tmp_path / "servo"))
    sim.start()
    proc = NodeProcess("dhc_servo_driver", "servo_driver", "/r1",
                       {"port": str(tmp_path / "servo"), "reconnect_period_s": 0.3}, tmp_path)
    try:
        js = []
        ros.create_subscription(JointState, "/r1/joint_states", js.append, 10)
        pub = ros.create_publisher(Float64, "/r1/pan/command", 10)
        assert spin_until(ros, lambda: len(js) > 0, 20), proc.log()
        pub.publish(Float64(data=0.9))
        assert spin_until(ros, lambda: abs(sim.angle() - 0.9) < 0.002, 10), proc.log()
        sim.brown_out(boot_time_s=0.1)                  # torque off, RAM reset: goals ignored
        assert spin_until(ros, lambda: sim.register("torque_enable") == 1
                          and sim.register("goal_position") == ct.radians_to_counts(0.9), 5), proc.log()
        pub.publish(Float64(data=-0.5))
        assert spin_until(ros, lambda: abs(sim.angle() + 0.5) < 0.002, 10), proc.log()
        assert "rebooted or browned out" in proc.log()
        sim.unplug()
        spin_until(ros, lambda: False, 1.0)
        pub.publish(Float64(data=0.2))                  # kept while the bus is gone
        sim.replug()
        n = len(js)
        # wait for the reported angle too: joint_states in flight still show the servo moving
        assert spin_until(ros, lambda: len(js) > n + 5 and abs(sim.angle() - 0.2) < 0.002
                          and abs(js[-1].position[0] - 0.2) < 0.002, 10), proc.log()
        assert abs(js[-1].position[0] - 0.2) < 0.002
        assert proc.alive() and "reconnected" in proc.log()
    finally:
        proc.stop()
        sim.stop()
