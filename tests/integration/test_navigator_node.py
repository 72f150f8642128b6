"""navigator over DDS, driving a kinematic robot the test closes the loop on: a transit
target is reached within tolerance; a transit target a stopped teammate stands next to
(a failed robot parked on a cluster's entry pose) is given up after the re-planning
timeout and reported finished, instead of being chased for ever."""
import math
import time

import numpy as np
import pytest

from rosutil import NodeProcess, spin_until

TIMEOUT_S = 1.5          # waypoint_timeout_s of the node under test
MAX_STEP_S = 0.1         # longest interval the kinematic robot integrates in one step [s]
DEADMAN_S = 0.5          # the robot stops when cmd_vel has been silent this long [s]


@pytest.fixture(scope="module")
def lab_bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    out = tmp_path_factory.mktemp("bundle") / "lab"
    build_bundle(load_scenario("vii-lab"), out, workers=1, progress=False)
    return out


class KinematicRobot:
    """Unicycle integrating the navigator's cmd_vel; publishes mocap/pose (PoseStamped)."""

    def __init__(self, node, x, y, yaw, stamped=False):
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        self.node, self.x, self.y, self.yaw = node, x, y, yaw
        self.v = self.w = 0.0
        self.frames = set()                     # frame ids of stamped commands
        self._last_step = self._last_cmd = None  # time.monotonic() of the last step / command
        self.pub = node.create_publisher(PoseStamped, "/r1/mocap/pose", 10)
        node.create_subscription(TwistStamped if stamped else Twist, "/r1/cmd_vel", self._on_cmd, 10)
        self._msg_type = PoseStamped

    def _on_cmd(self, msg):
        if hasattr(msg, "header"):
            self.frames.add(msg.header.frame_id)
            msg = msg.twist
        self.v, self.w = msg.linear.x, msg.angular.z
        self._last_cmd = time.monotonic()

    def step(self):
        """Integrate the current command over the wall-clock time since the last step
        (at most MAX_STEP_S: a stalled test process does not make the robot jump), and
        stop when commands have been silent for DEADMAN_S, as the base driver does.
        The spin loop calls this once per callback, so a fixed dt per call would make the
        robot move faster than commanded whenever messages arrive quickly."""
        now = time.monotonic()
        dt = 0.0 if self._last_step is None else min(now - self._last_step, MAX_STEP_S)
        self._last_step = now
        if self._last_cmd is None or now - self._last_cmd > DEADMAN_S:
            self.v = self.w = 0.0
        self.x += self.v * math.cos(self.yaw) * dt
        self.y += self.v * math.sin(self.yaw) * dt
        self.yaw += self.w * dt
        m = self._msg_type()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.header.frame_id = "map"
        m.pose.position.x, m.pose.position.y = self.x, self.y
        m.pose.orientation.z, m.pose.orientation.w = math.sin(self.yaw / 2), math.cos(self.yaw / 2)
        self.pub.publish(m)


def run_transit(tmp_path, bundle, start, target, mate, stamped=False, robot_out=None):
    """Drive a transit task to ``target`` with teammate r2 parked at ``mate``; returns
    (finished, final (x, y), seconds until finished, navigator log). ``stamped``: the
    navigator publishes (and the robot takes) TwistStamped; ``robot_out`` (a list) gets the robot."""
    import rclpy
    from dhc_interfaces.msg import NavigationTask, TaskStatus
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    params = dict(bundle_path=str(bundle), robot_id="r1", teammates="[r2]", waypoint_timeout_s=TIMEOUT_S,
                  enable_stamped_cmd_vel=stamped)
    proc = NodeProcess("dhc_navigation", "navigator", "/r1", params, tmp_path)
    rclpy.init()
    node = rclpy.create_node("navigator_test")
    try:
        robot = KinematicRobot(node, *start, stamped=stamped)
        if robot_out is not None:
            robot_out.append(robot)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        task_pub = node.create_publisher(NavigationTask, "/r1/auction/task", latched)
        mate_pub = node.create_publisher(TaskStatus, "/r2/task_status", 10)
        statuses = []
        node.create_subscription(TaskStatus, "/r1/task_status", statuses.append, 50)

        def tick():
            robot.step()
            m = TaskStatus(robot_id="r2")
            m.position.x, m.position.y = mate
            mate_pub.publish(m)
            return False

        # the navigator is up and tracking the pose once it reports a position
        assert spin_until(node, lambda: tick() or any(abs(s.position.x - start[0]) < 1e-6 for s in statuses),
                          30, step_s=0.02), proc.log()
        task = NavigationTask(sequence=1, mode=NavigationTask.MODE_TRANSIT, cluster_id=0, entry_index=-1)
        task.target.x, task.target.y = target
        task_pub.publish(task)
        t0 = node.get_clock().now().nanoseconds * 1e-9

        def done():
            tick()
            return any(s.task_sequence == 1 and s.finished for s in statuses)

        finished = spin_until(node, done, 6 * TIMEOUT_S + 20, step_s=0.02)
        took = node.get_clock().now().nanoseconds * 1e-9 - t0
        return finished, (robot.x, robot.y), took, proc.log()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.stop()


def test_transit_target_reached(ros_domain, tmp_path, lab_bundle):
    start, target = (0.3, 0.3, 0.0), (0.9, 0.45)
    finished, (x, y), _, log = run_transit(tmp_path, lab_bundle, start, target, mate=(2.5, 2.5))
    assert finished, log
    assert math.dist((x, y), target) <= 0.03 + 0.01, (x, y)     # position_tolerance_m + one step
    assert "held by" not in log


def test_transit_target_reached_with_stamped_cmd_vel(ros_domain, tmp_path, lab_bundle):
    """enable_stamped_cmd_vel: the navigator publishes TwistStamped (frame base_link) and a
    robot that takes only TwistStamped gets there."""
    start, target = (0.3, 0.3, 0.0), (0.9, 0.45)
    robots = []
    finished, (x, y), _, log = run_transit(tmp_path, lab_bundle, start, target, mate=(2.5, 2.5), stamped=True,
                                           robot_out=robots)
    assert finished, log
    assert math.dist((x, y), target) <= 0.03 + 0.01, (x, y)
    assert robots[0].frames == {"base_link"}


def test_transit_target_held_by_a_stopped_teammate_is_given_up(ros_domain, tmp_path, lab_bundle):
    start, target = (0.3, 0.3, 0.0), (0.9, 0.45)
    mate = (target[0] + 0.40, target[1])          # inside the repulsion reach, outside the goal's keep-out
    finished, (x, y), took, log = run_transit(tmp_path, lab_bundle, start, target, mate)
    assert finished, log
    assert "is held by r2" in log, log
    assert took >= 2 * TIMEOUT_S                  # re-planned once before giving up
    assert math.dist((x, y), target) > 0.03       # it stopped short: the target was not reachable
    assert math.dist((x, y), mate) >= 0.34 + 0.02 # and kept clear of the teammate (2 robot radii)


def test_late_older_task_never_replaces_the_current_one(ros_domain, tmp_path, lab_bundle):
    import rclpy
    from dhc_interfaces.msg import NavigationTask, TaskStatus
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    params = dict(bundle_path=str(lab_bundle), robot_id="r1", teammates="[r2]")
    proc = NodeProcess("dhc_navigation", "navigator", "/r1", params, tmp_path)
    rclpy.init()
    node = rclpy.create_node("navigator_test")
    try:
        robot = KinematicRobot(node, 0.3, 0.3, 0.0)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        task_pub = node.create_publisher(NavigationTask, "/r1/auction/task", latched)
        statuses = []
        node.create_subscription(TaskStatus, "/r1/task_status", statuses.append, 50)

        def tick():
            robot.step()
            return False

        old = NavigationTask(sequence=1, mode=NavigationTask.MODE_TRANSIT, cluster_id=0, entry_index=-1)
        old.header.stamp = node.get_clock().now().to_msg()
        old.target.x, old.target.y = 0.9, 0.45
        new = NavigationTask(sequence=2, mode=NavigationTask.MODE_DONE, cluster_id=-1, entry_index=-1)
        new.header.stamp = node.get_clock().now().to_msg()
        task_pub.publish(new)
        assert spin_until(node, lambda: tick() or any(s.task_sequence == 2 and s.finished for s in statuses),
                          30, step_s=0.02), proc.log()
        task_pub.publish(old)                     # the older task, delivered late
        assert spin_until(node, lambda: tick() or "task 1 is older than the current task 2" in proc.log(),
                          10, step_s=0.02), proc.log()
        n = len(statuses)
        spin_until(node, lambda: tick() or len(statuses) >= n + 5, 10, step_s=0.02)
        assert statuses[-1].task_sequence == 2 and statuses[-1].mode == NavigationTask.MODE_DONE
        assert math.dist((robot.x, robot.y), (0.3, 0.3)) < 1e-9      # it never drove off
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.stop()


def test_a_landmark_whose_planned_view_failed_gets_one_make_up_view(ros_domain, tmp_path, lab_bundle):
    """Busy task on the lab's cluster 0 (entry 0), whose plan views landmark 1 once (at
    waypoint 3). The test plays the servo (joint_states follow pan/command), the capture
    service and the filter: every capture fuses every landmark but 1. At the end of the
    trajectory the navigator views landmark 1 once more, from the waypoint at a planned
    range nearest to it (makeup_waypoint), captures there, and then finishes the task."""
    import rclpy
    from dhc_interfaces.msg import LandmarkEstimate, LandmarkEstimateArray, NavigationTask, TaskStatus
    from planner_core.bundle import load_bundle
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    from dhc_navigation.makeup import makeup_waypoint, planned_view_ranges

    bundle = load_bundle(lab_bundle)
    cluster = next(c for c in bundle.clusters if int(c.id) == 0)
    traj = cluster.trajectories[0]
    wps, observe, targets = np.asarray(traj.waypoints)[:, :2], np.asarray(traj.observe), np.asarray(traj.targets)
    never = 1
    assert list(targets[observe]).count(never) == 1
    priors = {int(i): np.asarray(m) for i, m in zip(bundle.landmarks.ids, bundle.landmarks.means)}
    failed = {int(np.flatnonzero(observe & (targets == never))[0])}
    want = makeup_waypoint(wps, priors[never], planned_view_ranges(wps, observe, targets, priors), failed, wps[-1])
    assert want is not None and want not in failed

    params = dict(bundle_path=str(lab_bundle), robot_id="r1", teammates="[r2]", observation_retries=0,
                  observation_wait_s=0.3, pan_settle_s=0.0, max_speed_mps=0.4, waypoint_timeout_s=20.0)
    proc = NodeProcess("dhc_navigation", "navigator", "/r1", params, tmp_path)
    rclpy.init()
    node = rclpy.create_node("navigator_test")
    try:
        robot = KinematicRobot(node, *wps[0], 0.0)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        task_pub = node.create_publisher(NavigationTask, "/r1/auction/task", latched)
        js_pub = node.create_publisher(JointState, "/r1/joint_states", 10)
        est_pub = node.create_publisher(LandmarkEstimateArray, "/r1/landmarks/estimates", 10)
        pan = [0.0]
        node.create_subscription(Float64, "/r1/pan/command", lambda m: pan.__setitem__(0, m.data), 10)
        counts = {i: 0 for i in priors}
        captures = []

        def on_capture(request, response):
            captures.append((robot.x, robot.y))
            for i in counts:
                counts[i] += i != never
            response.success, response.message = True, "captured"
            return response
        node.create_service(Trigger, "/r1/stereo/capture", on_capture)
        statuses = []
        node.create_subscription(TaskStatus, "/r1/task_status", statuses.append, 50)

        def tick():
            robot.step()
            js_pub.publish(JointState(name=["pan_joint"], position=[pan[0]]))
            msg = LandmarkEstimateArray()
            for i, n in counts.items():
                e = LandmarkEstimate(landmark_id=i, n_observations=n)
                e.position.x, e.position.y, e.position.z = (float(v) for v in priors[i])
                msg.estimates.append(e)
            est_pub.publish(msg)
            return False

        assert spin_until(node, lambda: tick() or any(s.ready for s in statuses), 60, step_s=0.02), proc.log()
        task = NavigationTask(sequence=1, mode=NavigationTask.MODE_BUSY, cluster_id=0,
                              entry_index=int(getattr(traj, "entry_index", 0)))
        task.header.stamp = node.get_clock().now().to_msg()
        task_pub.publish(task)
        assert spin_until(node, lambda: tick() or any(s.task_sequence == 1 and s.finished for s in statuses),
                          240, step_s=0.02), proc.log()
        log = proc.log()
        line = f"landmark {never} has no fused observation after its planned views; one more view from waypoint {want}"
        assert log.count(line) == 1, log
        assert f"landmark {never} not observed at waypoint {len(wps)}" in log      # the make-up view, failed too
        # one capture per planned view and one at the make-up waypoint, the last one there
        assert len(captures) == int(observe.sum()) + 1, captures
        assert math.dist(captures[-1], wps[want]) <= 0.05, (captures[-1], wps[want])
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.stop()
