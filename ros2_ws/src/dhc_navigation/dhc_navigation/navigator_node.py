"""``navigator``: executes the auction coordinator's current task (paper §V, §VII).

* busy (``NavigationTask.MODE_BUSY``): PID waypoint tracking of the bundle trajectory
  xi_{p,j} of the task's cluster and entry; at every observation waypoint the robot
  stops, points the pan servo at the landmark being observed (its current estimate, or
  the prior mean before the first observation; the goal is fixed when pointing starts),
  waits until the servo has read on target continuously for ``pan_settle_s``, and
  triggers a stereo capture (``stereo/capture``, std_srvs/Trigger); if the filter does not
  fuse the target, a retry re-aims at where the triangulation saw it without measuring it
  (``landmarks/sightings``: cut by the image border, in one camera only), else re-points
  with ``pan_jitter_rad`` or steps sideways (``observation_retries``); a landmark of the
  cluster that has no fused observation at the end of the trajectory gets one more view
  from another waypoint of it (``makeup_views``);
* transit / depot: to the target, with the potential field keeping clear of landmarks
  and other robots;
* done: stop.

Every segment (to the next waypoint, entry point or the depot) is planned around the
landmarks first (:func:`dhc_navigation.path_planner.plan_path`: shortest path keeping
``robot_radius_m + landmark_radius_m + path_clearance_m`` from every ball), so a ball on
the straight line is driven around. A segment not finished in ``waypoint_timeout_s`` is
planned again around the teammates' last positions too (a stopped or failed robot in
the way); a busy waypoint still blocked after that is observed from where the robot is,
a transit or depot target is given up only when a teammate stands on it (within
``2 robot_radius_m + repulsion_distance_m + position_tolerance_m``: e.g. a failed robot
parked on the entry pose of the cluster it was sensing) and re-planning did not help; the
robot then stops where it is and reports the target finished. Otherwise it keeps trying
(the auction needs the robot there).

Subscribes ``mocap/pose`` (PoseStamped), ``auction/task`` (NavigationTask, latched),
``joint_states``, ``landmarks/estimates``, ``landmarks/sightings`` and the teammates'
``/<mate>/task_status``;
publishes ``cmd_vel`` (Twist, or TwistStamped in ``base_frame`` with
``enable_stamped_cmd_vel``), ``pan/command`` (Float64, rad) and ``task_status``.

A runtime set of the speed and turn-rate limits, the PID gains, the tolerances, the
potential field's gain and distance, and the observation / capture timing is applied
from the next control tick on (a gain change restarts the PIDs); the rates, the
geometry (radii, rig offset) and the inputs are read-only.

``task_status`` (at ``status_rate_hz`` and on every change, from the first motion-capture
pose on: its position is the robot's) carries ``ready`` once the
pose, the pan angle, the capture service and the filter's estimates have all been heard
(the auction coordinator starts only then), and ``distance_m``: the path driven, counted
only while the navigator commands motion (and ``motion_coast_s`` after), in steps of at
least ``distance_step_m``, so motion-capture noise on a standing robot never adds to it.
"""
import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from dhc_interfaces.msg import LandmarkEstimateArray, LandmarkSighting, NavigationTask, TaskStatus
from dhc_navigation.controller import (ControllerParams, DistanceCounter, PosePredictor, SettleTimer,
                                      WaypointController, wrap_angle)
from dhc_navigation.makeup import makeup_waypoint, planned_view_ranges
from dhc_navigation.path_planner import plan_path
from dhc_navigation.sightings import SightingMemory, pan_goal
from dhc_ros_util import DEFAULT_MOCAP_FRAME_IDS, LATCHED, RELIABLE, SENSOR, PoseFrameFilter, declare_parameters, run_node

PARAMETERS = {
    "robot_id": ("r1", "this robot's name"),
    "bundle_path": ("", "policy bundle directory"),
    "map_frame": ("map", "frame id of task_status positions (the motion-capture frame)"),
    "teammates": ([""], "names of the other robots (their task_status gives their positions)"),
    "control_rate_hz": (20.0, "control loop rate [Hz]", {"range": (1.0, 200.0)}),
    "max_speed_mps": (0.20, "forward speed limit [m/s]", {"range": (0.01, 2.0), "dynamic": True}),
    "min_speed_mps": (0.03, "smallest non-zero forward speed [m/s] (Create speed resolution ~28.5 mm/s)",
                      {"range": (0.0, 1.0), "dynamic": True}),
    "max_turn_rate_radps": (1.2, "turn-rate limit [rad/s]", {"range": (0.01, 10.0), "dynamic": True}),
    "min_turn_rate_radps": (0.25, "smallest non-zero turn rate [rad/s] (wheel speed resolution)",
                            {"range": (0.0, 5.0), "dynamic": True}),
    "position_tolerance_m": (0.03, "waypoint reached within this distance [m]",
                             {"range": (0.001, 1.0), "dynamic": True}),
    "heading_kp": (2.0, "heading PID proportional gain [1/s]", {"range": (0.0, 100.0), "dynamic": True}),
    "heading_kd": (0.05, "heading PID derivative gain [-]", {"range": (0.0, 100.0), "dynamic": True}),
    "speed_kp": (1.0, "range PID proportional gain [1/s]", {"range": (0.0, 100.0), "dynamic": True}),
    "robot_radius_m": (0.17, "robot radius for the potential field [m]", {"range": (0.01, 2.0)}),
    "landmark_radius_m": (0.05, "keep-out radius of a landmark (ball on its stand) [m]", {"range": (0.0, 2.0)}),
    "repulsion_gain": (0.02, "potential-field gain [m^2]", {"range": (0.0, 10.0), "dynamic": True}),
    "repulsion_distance_m": (0.12, "clearance at which repulsion starts [m]", {"range": (0.0, 5.0), "dynamic": True}),
    "pan_tolerance_rad": (0.0175, "servo pointing accuracy required before a capture [rad] (paper: 1 deg)",
                          {"range": (0.0001, 1.0), "dynamic": True}),
    "pan_settle_s": (0.2, "the servo must read on target continuously this long before a capture [s]",
                     {"range": (0.0, 10.0)}),
    "pan_timeout_s": (4.0, "give up pointing after this long and capture anyway [s]",
                      {"range": (0.0, 120.0), "dynamic": True}),
    "pan_joint": ("pan_joint", "name of the pan joint in joint_states"),
    "rig_forward_m": (0.0, "rig pan axis offset ahead of the robot centre [m]", {"range": (-5.0, 5.0)}),
    "capture_timeout_s": (5.0, "stereo capture service timeout [s]", {"range": (0.1, 120.0), "dynamic": True}),
    "captures_per_observation": (1, "stereo captures at each observation waypoint",
                                 {"range": (1, 100), "dynamic": True}),
    "observation_wait_s": (1.0, "wait this long for the filter to fuse the target after a capture [s]",
                           {"range": (0.0, 60.0), "dynamic": True}),
    "observation_retries": (3, "retries when the target was not fused: a plain re-aim at a fresh border / "
                               "one-camera sighting of it (reaim_min_rad), else 1st re-points with pan_jitter_rad, "
                               "2nd / 3rd step sidestep_m left / right of the waypoint (parallax separates crowded "
                               "balls)",
                               {"range": (0, 3), "dynamic": True}),
    "pan_jitter_rad": (0.08, "pan offset of the first retry [rad]", {"range": (0.0, 1.0), "dynamic": True}),
    "makeup_views": (True, "after a busy trajectory, view each landmark of the cluster that still has no fused "
                           "observation once more, from another waypoint of the trajectory at a planned range"),
    "reaim_min_rad": (0.05, "a sighting of the target (landmarks/sightings) bearing at least this far from the pan "
                            "goal that failed becomes the waypoint's aim; if the ball was cut by the image border "
                            "or seen by one camera only, the retry just re-aims [rad]",
                      {"range": (0.0, 3.2), "dynamic": True}),
    "sighting_max_age_s": (10.0, "sightings older than this are not used [s]", {"range": (0.1, 3600.0)}),
    "sidestep_m": (0.10, "sideways step of the second and third retries [m]", {"range": (0.0, 1.0), "dynamic": True}),
    "status_rate_hz": (5.0, "task_status rate when nothing changes [Hz]", {"range": (0.1, 100.0)}),
    "path_clearance_m": (0.05, "planned paths keep this much more than robot + landmark radius from every ball [m]",
                         {"range": (0.0, 2.0), "dynamic": True}),
    "via_tolerance_m": (0.06, "an intermediate point of a planned path is passed within this distance [m]",
                        {"range": (0.001, 1.0), "dynamic": True}),
    "distance_step_m": (0.02, "the driven distance is summed in straight pieces at least this long [m]",
                        {"range": (0.0001, 1.0)}),
    "motion_coast_s": (0.3, "motion after the last non-zero cmd_vel still counts as driven distance [s]",
                       {"range": (0.0, 10.0), "dynamic": True}),
    "max_pose_age_s": (1.0, "control uses the mocap pose predicted to now from the commands sent since its "
                            "stamp; a pose older than this stops the robot until a fresh one arrives [s]",
                            {"range": (0.01, 60.0)}),
    "waypoint_timeout_s": (15.0, "a waypoint not reached in this long (blocked, e.g. by a failed robot) "
                                 "is given up: observe from where the robot is and go on [s]",
                                 {"range": (0.1, 3600.0), "dynamic": True}),
    "enable_stamped_cmd_vel": (False, "false: cmd_vel is geometry_msgs/Twist; true: geometry_msgs/TwistStamped "
                                      "stamped now in base_frame (Nav2's parameter of the same name)"),
    "base_frame": ("base_link", "frame id of a stamped cmd_vel"),
    "mocap_frame_ids": (list(DEFAULT_MOCAP_FRAME_IDS), "frame ids of mocap/pose taken as the map frame (vrpn_mocap "
                        "stamps 'world'); poses in any other frame are dropped with a rate-limited warning"),
}


#: Rejection reasons of a sighting that a re-aimed retry can cure (the ball's place in the
#: image was the problem); any other (an occluding ball) keeps the usual retry, which steps
#: sideways for parallax, but aims at the sighting too.
REAIM_REASONS = frozenset({"border", "missing", "too_small"})

#: Navigator parameters baked into the WaypointController (a runtime set rebuilds it).
CONTROLLER_PARAMETERS = {"max_speed_mps", "max_turn_rate_radps", "position_tolerance_m", "heading_kp",
                         "heading_kd", "speed_kp", "repulsion_gain", "repulsion_distance_m"}


def controller_params(p):
    """The :class:`ControllerParams` of the navigator parameters ``p``."""
    return ControllerParams(
        max_speed=p["max_speed_mps"], max_turn_rate=p["max_turn_rate_radps"],
        position_tolerance=p["position_tolerance_m"], heading_kp=p["heading_kp"],
        heading_kd=p["heading_kd"], speed_kp=p["speed_kp"],
        robot_radius=p["robot_radius_m"], repulsion_gain=p["repulsion_gain"],
        repulsion_distance=p["repulsion_distance_m"])


def _stamp(t):
    """builtin_interfaces/Time as float seconds."""
    return t.sec + 1e-9 * t.nanosec


class Navigator(Node):
    """Task execution state machine (see module docstring)."""

    def __init__(self):
        super().__init__("navigator")
        self.p = declare_parameters(self, PARAMETERS, apply=self._apply_parameters)
        from planner_core.bundle import load_bundle
        self.bundle = load_bundle(self.p["bundle_path"])
        self.clusters = {int(c.id): c for c in self.bundle.clusters}
        self.trajectories = {(int(c.id), int(getattr(t, "entry_index", n))): t
                             for c in self.bundle.clusters for n, t in enumerate(c.trajectories)}
        lm = self.bundle.landmarks
        self.priors = {int(i): np.asarray(m, float) for i, m in zip(lm.ids, lm.means)}
        self.estimates = dict(self.priors)
        self.landmark_obstacles = np.array([[m[0], m[1], self.p["landmark_radius_m"]]
                                            for m in self.priors.values()]).reshape(-1, 3)
        self.controller = WaypointController(controller_params(self.p))
        self.pan_settle = SettleTimer(self.p["pan_settle_s"])
        self.pan_target = 0.0                   # pan goal of the current observation, rad
        self.pose = None                        # last measured pose (x, y, yaw)
        self.predictor = PosePredictor(self.p["max_pose_age_s"])
        self.pan = None
        self.counts = {}
        self.mates = {}
        self.task = None
        self.odometer = DistanceCounter(self.p["distance_step_m"])
        self.moving_until = -math.inf           # monotonic time the commanded motion ends
        self.estimates_heard = False
        self.sightings = SightingMemory(self.p["sighting_max_age_s"])
        self.aim_point = None                   # a sighting the current retry points at, (3,) m
        self.attempt_stamp = -math.inf          # ROS time of the current observation's first capture, s
        self._reset_progress()
        cb = ReentrantCallbackGroup()
        # tasks and the control loop share one mutually exclusive group: tasks are handled
        # in arrival order and never while the control loop is using the current one
        control = MutuallyExclusiveCallbackGroup()
        self.cmd_pub = self.create_publisher(TwistStamped if self.p["enable_stamped_cmd_vel"] else Twist,
                                             "cmd_vel", RELIABLE)
        self.pan_pub = self.create_publisher(Float64, "pan/command", RELIABLE)
        self.status_pub = self.create_publisher(TaskStatus, "task_status", RELIABLE)
        self.pose_frames = PoseFrameFilter(self.get_logger(), self.p["mocap_frame_ids"])
        self.create_subscription(PoseStamped, "mocap/pose", self._on_pose, SENSOR, callback_group=cb)
        self.create_subscription(NavigationTask, "auction/task", self._on_task, LATCHED, callback_group=control)
        self.create_subscription(JointState, "joint_states", self._on_joints, SENSOR, callback_group=cb)
        self.create_subscription(LandmarkEstimateArray, "landmarks/estimates", self._on_estimates, RELIABLE,
                                 callback_group=cb)
        self.create_subscription(LandmarkSighting, "landmarks/sightings", self._on_sighting, RELIABLE,
                                 callback_group=cb)
        for mate in self.p["teammates"]:
            if mate:
                self.create_subscription(TaskStatus, f"/{mate}/task_status",
                                         lambda m, n=mate: self.mates.__setitem__(n, (m.position.x, m.position.y)),
                                         RELIABLE, callback_group=cb)
        self.capture = self.create_client(Trigger, "stereo/capture", callback_group=cb)
        self.dt = 1.0 / self.p["control_rate_hz"]
        self.create_timer(self.dt, self._control, callback_group=control)
        self.create_timer(1.0 / self.p["status_rate_hz"], self._publish_status, callback_group=cb)

    # inputs -----------------------------------------------------------------------------
    def _on_pose(self, msg):
        if not self.pose_frames.accept(msg):
            return
        q = msg.pose.orientation
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        self.pose = (msg.pose.position.x, msg.pose.position.y, yaw)
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.predictor.measured(stamp, self.pose)
        self.odometer.update(self.pose[:2], time.monotonic() <= self.moving_until)

    def _on_joints(self, msg):
        names = list(msg.name)
        if self.p["pan_joint"] in names:
            k = names.index(self.p["pan_joint"])
        elif not names and len(msg.position) == 1:
            k = 0                               # an unnamed single joint is the pan
        else:
            return
        if k < len(msg.position):
            self.pan = float(msg.position[k])

    def _on_estimates(self, msg):
        self.estimates_heard = True
        for e in msg.estimates:
            self.counts[int(e.landmark_id)] = int(e.n_observations)
            if e.n_observations > 0:
                self.estimates[int(e.landmark_id)] = np.array([e.position.x, e.position.y, e.position.z])

    def _on_sighting(self, msg):
        point = (msg.point.x, msg.point.y, msg.point.z)
        if not self.sightings.add(int(msg.landmark_id), _stamp(msg.header.stamp), point, msg.reason):
            self.get_logger().warning(f"sighting of landmark {msg.landmark_id} ignored (non-finite or older)",
                                      throttle_duration_sec=5.0)

    def _on_task(self, msg):
        if self.task is not None:
            if msg.sequence == self.task.sequence:
                return
            if _stamp(msg.header.stamp) < _stamp(self.task.header.stamp):
                # an older task delivered late must never replace a newer one (the robot
                # would drive off to a cluster the auction has since given away)
                self.get_logger().warning(f"task {msg.sequence} is older than the current task "
                                          f"{self.task.sequence}; ignored")
                return
        if msg.mode == NavigationTask.MODE_BUSY and (msg.cluster_id, msg.entry_index) not in self.trajectories:
            self.get_logger().error(f"task {msg.sequence}: no trajectory for cluster {msg.cluster_id} "
                                    f"entry {msg.entry_index}; ignored")
            return
        self.task = msg
        self._reset_progress()
        if msg.mode == NavigationTask.MODE_BUSY:
            traj = self.trajectories[(msg.cluster_id, msg.entry_index)]
            self.waypoints = np.asarray(traj.waypoints, dtype=float)[:, :2]
            self.observe = np.asarray(traj.observe, dtype=bool)
            self.targets = np.asarray(traj.targets, dtype=int)
            self.length = float(traj.length)
            self.planned = len(self.waypoints)
        elif msg.mode in (NavigationTask.MODE_TRANSIT, NavigationTask.MODE_DEPOT):
            self.waypoints = np.array([[msg.target.x, msg.target.y]])
            self.observe = np.zeros(1, bool)
            self.targets = -np.ones(1, int)
            self.length = 0.0 if self.pose is None else math.dist(self.pose[:2], self.waypoints[0])
        self.get_logger().info(f"task {msg.sequence}: mode {msg.mode} cluster {msg.cluster_id} "
                               f"entry {msg.entry_index}, {len(self.waypoints)} waypoints")

    def _reset_progress(self):
        self.waypoints = np.zeros((0, 2))
        self.observe = np.zeros(0, bool)
        self.targets = np.zeros(0, int)
        self.index = 0
        self.length = 0.0
        self.finished = False
        self.phase = "drive"
        self.phase_since = time.monotonic()
        self.route = None                       # via points to the current target (None: plan next tick)
        self.replans = 0
        self.captures_done = 0
        self.capture_future = None
        self.retries = 0
        self.count_before = 0
        self.sidestep = None
        self.planned = 0                        # waypoints of the plan (make-up views follow)
        self.failed_views = {}                  # landmark id -> planned waypoints where it failed
        self.makeup_done = set()                # landmarks given their make-up view
        self.controller.reset()

    # control ------------------------------------------------------------------------------
    def _stop(self):
        self._send(Twist())

    def _send(self, twist):
        self.predictor.command(self._ros_now(), twist.linear.x, twist.angular.z)
        if self.p["enable_stamped_cmd_vel"]:
            msg = TwistStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.p["base_frame"]
            msg.twist = twist
            twist = msg
        self.cmd_pub.publish(twist)

    def _apply_parameters(self, changes):
        """Runtime set of dynamic parameters; the controller is rebuilt when one of its own changed."""
        if set(changes) & CONTROLLER_PARAMETERS:
            self.controller = WaypointController(controller_params({**self.p, **changes}))  # ValueError refuses

    def _ros_now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _pose_now(self):
        """The pose predicted to now (latency compensation), or None (and stop) if it is stale."""
        now = self._ros_now()
        pose = self.predictor.predict(now)
        if pose is None:
            self._stop()
            self.get_logger().warning(f"motion-capture pose is {self.predictor.age(now):.2f} s old "
                                      f"(> max_pose_age_s {self.p['max_pose_age_s']}); holding still",
                                      throttle_duration_sec=2.0)
        return pose

    def _measured_at(self, target):
        """Whether the last *measured* pose is within ``position_tolerance_m`` of ``target``."""
        return math.dist(self.pose[:2], target) <= self.p["position_tolerance_m"]

    def _obstacles(self):
        mates = np.array([[x, y, self.p["robot_radius_m"]] for x, y in self.mates.values()]).reshape(-1, 3)
        return np.vstack([self.landmark_obstacles, mates])

    def _control(self):
        if self.pose is None or self.task is None or self.finished:
            if self.task is not None:
                self._stop()
            return
        if self.task.mode == NavigationTask.MODE_DONE:
            self.finished = True
            self._stop()
            self._publish_status()
            return
        if self.index >= len(self.waypoints):
            self._finish()
            return
        if self.phase == "drive":
            target = self._drive_target()
            pose = self._pose_now()
            if target is None or pose is None:
                return
            v, w, reached = self.controller.command(pose, target, self.dt, self._obstacles())
            if reached and not self._measured_at(target):
                # the prediction says so, the last measured pose not yet: hold still until
                # the measurement catches up (the prediction then falls back onto it)
                reached, v, w = False, 0.0, 0.0
            if not reached and time.monotonic() - self.phase_since > self.p["waypoint_timeout_s"]:
                reached = self._blocked()
            if reached:
                self._stop()
                self.controller.reset()
                if self.observe[self.index] and self.targets[self.index] >= 0:
                    self._start_pointing()
                else:
                    self._advance()
                return
            self._send(self._twist(v, w))
        elif self.phase == "sidestep":
            pose = self._pose_now()
            if pose is None:
                return
            v, w, reached = self.controller.command(pose, self.sidestep, self.dt, self._obstacles())
            if not reached and time.monotonic() - self.phase_since > self.p["waypoint_timeout_s"]:
                self.get_logger().warning("sidestep not reached (blocked?); observing from here")
                reached = True
            if reached:
                self._stop()
                self.controller.reset()
                self._start_pointing(keep_retries=True)
            else:
                self._send(self._twist(v, w))
        elif self.phase == "verify":
            self._stop()
            lid = int(self.targets[self.index])
            if self.counts.get(lid, 0) > self.count_before:
                self._advance()
            elif time.monotonic() - self.phase_since > self.p["observation_wait_s"]:
                self._retry_observation(lid)
        elif self.phase == "point":
            self._stop()
            # the goal is latched when pointing starts (the base is stopped): recomputing it from
            # every noisy motion-capture pose would make the servo chase the noise while we image
            target_angle = self.pan_target
            ok = self.pan is not None and abs(wrap_angle(self.pan - target_angle)) <= self.p["pan_tolerance_rad"]
            now = time.monotonic()
            settled = self.pan_settle.update(ok, now)
            if settled or now - self.phase_since > self.p["pan_timeout_s"]:
                if not ok:
                    self.get_logger().warning("servo did not reach the pan goal in time; capturing anyway")
                self._request_capture()
            else:
                self.pan_pub.publish(Float64(data=target_angle))
        elif self.phase == "capture":
            self._stop()
            fut = self.capture_future
            if fut is not None and fut.done():
                res = fut.result()
                if res is not None and not res.success and res.message.startswith("waiting"):
                    self.get_logger().info(f"capture not possible yet ({res.message}); retrying",
                                           throttle_duration_sec=2.0)
                    if time.monotonic() - self.phase_since > 0.5:
                        self._request_capture()
                    return
                if res is None or not res.success:
                    self.get_logger().warning(f"capture failed: {getattr(res, 'message', 'no response')}")
                self.captures_done += 1
                if self.captures_done >= self.p["captures_per_observation"]:
                    self.phase, self.phase_since = "verify", time.monotonic()
                else:
                    self._request_capture()
            elif time.monotonic() - self.phase_since > self.p["capture_timeout_s"]:
                self.get_logger().error("capture timed out; moving on")
                self._advance()

    def _plan(self, goal, around_mates=False):
        """Via points to ``goal`` around the landmarks (and the teammates), goal excluded."""
        obstacles = np.array([[m[0], m[1], self.p["landmark_radius_m"]] for m in self.estimates.values()]).reshape(-1, 3)
        if around_mates and self.mates:
            mates = np.array([[x, y, self.p["robot_radius_m"]] for x, y in self.mates.values()])
            obstacles = np.vstack([obstacles, mates])
        path = plan_path(self.pose[:2], goal, obstacles, self.p["robot_radius_m"] + self.p["path_clearance_m"])
        return [tuple(p) for p in path[:-1]]

    def _drive_target(self):
        """The point to drive to now: the next via point of the planned route, else the waypoint."""
        goal = self.waypoints[self.index]
        if self.route is None:
            self.route = self._plan(goal)
        while self.route and math.dist(self.pose[:2], self.route[0]) <= self.p["via_tolerance_m"]:
            self.route.pop(0)
            self.controller.reset()
        return self.route[0] if self.route else goal

    def _blocked(self):
        """The current segment timed out; returns whether to treat the waypoint as reached."""
        busy = self.task.mode == NavigationTask.MODE_BUSY
        goal = self.waypoints[self.index].round(3).tolist()
        holder = self._goal_holder()
        if not busy and self.replans > 0 and holder is not None:
            self.get_logger().warning(
                f"waypoint {self.index} {goal} is held by {holder} and not reachable after re-planning; "
                f"stopping at ({self.pose[0]:.3f}, {self.pose[1]:.3f}) as close as it gets")
            return True
        if self.replans == 0 or not busy:
            self.replans += 1
            self.route = self._plan(self.waypoints[self.index], around_mates=True)
            self.phase_since = time.monotonic()
            self.controller.reset()
            self.get_logger().warning(
                f"waypoint {self.index} {goal} not reached in {self.p['waypoint_timeout_s']} s (blocked?); "
                f"planned again around the teammates ({len(self.route)} via points, attempt {self.replans})")
            return False
        self.get_logger().warning(
            f"waypoint {self.index} {goal} still not reached after re-planning; observing from "
            f"({self.pose[0]:.3f}, {self.pose[1]:.3f})")
        return True

    def _goal_holder(self):
        """The teammate standing on the current waypoint (it cannot be reached), or None."""
        goal = self.waypoints[self.index][:2]
        reach = 2 * self.p["robot_radius_m"] + self.p["repulsion_distance_m"] + self.p["position_tolerance_m"]
        for name, (x, y) in self.mates.items():
            if math.dist(goal, (x, y)) <= reach:
                return name
        return None

    def _twist(self, v, w):
        t = Twist()
        if 0.0 < v < self.p["min_speed_mps"]:
            v = self.p["min_speed_mps"]
        if v == 0.0 and 0.0 < abs(w) < self.p["min_turn_rate_radps"]:
            w = math.copysign(self.p["min_turn_rate_radps"], w)
        t.linear.x, t.angular.z = float(v), float(w)
        if v != 0.0 or w != 0.0:
            self.moving_until = time.monotonic() + self.p["motion_coast_s"]
        return t

    def ready(self):
        """Pose, pan angle, capture service and the filter's estimates all heard."""
        return (self.pose is not None and self.pan is not None and self.estimates_heard
                and self.capture.service_is_ready())

    def _pan_goal(self, landmark):
        target = self.aim_point if self.aim_point is not None else \
            self.estimates.get(int(landmark), self.priors.get(int(landmark)))
        return pan_goal(self.pose, self.p["rig_forward_m"], target)

    def _jitter(self):
        return self.p["pan_jitter_rad"] if self.retries == 1 and self.aim_point is None else 0.0

    def _start_pointing(self, keep_retries=False):
        self.phase, self.phase_since = "point", time.monotonic()
        self.pan_settle.reset()
        self.captures_done = 0
        if not keep_retries:
            self.retries = 0
            self.sidestep = None
            self.aim_point = None
            self.attempt_stamp = math.inf       # set by the first capture
        self.count_before = self.counts.get(int(self.targets[self.index]), 0)
        self.pan_target = self._pan_goal(self.targets[self.index]) + self._jitter()
        self.pan_pub.publish(Float64(data=self.pan_target))

    def _retry_observation(self, lid):
        """The filter did not fuse the target: re-point, then step sideways, then give up."""
        if self.retries >= self.p["observation_retries"]:
            self.get_logger().warning(f"landmark {lid} not observed at waypoint {self.index} after "
                                      f"{self.retries} retries; moving on")
            if self.index < self.planned:
                self.failed_views.setdefault(lid, set()).add(self.index)
            self._advance()
            return
        self.retries += 1
        seen = self.sightings.since(lid, self.attempt_stamp, _stamp(self.get_clock().now().to_msg()))
        if seen is not None and self.pose is not None:
            miss = abs(wrap_angle(pan_goal(self.pose, self.p["rig_forward_m"], seen[0]) - self.pan_target))
            if miss >= self.p["reaim_min_rad"]:
                # from now on this waypoint aims where the ball was seen (the estimate is off)
                self.aim_point = seen[0]
                if seen[1] in REAIM_REASONS:
                    self.get_logger().info(f"landmark {lid} seen but not measured ({seen[1]}) {miss:.2f} rad off "
                                           f"the pan goal at waypoint {self.index}; retry {self.retries} re-aims at it")
                    self.attempt_stamp = math.inf
                    self._start_pointing(keep_retries=True)
                    return
        self.get_logger().info(f"landmark {lid} not fused at waypoint {self.index}; retry {self.retries}"
                               + (" (aiming where it was seen)" if self.aim_point is not None else ""))
        if self.retries >= 2 and self.p["sidestep_m"] > 0:
            x, y = self.waypoints[self.index]
            target = self.aim_point if self.aim_point is not None else self.estimates.get(lid, self.priors.get(lid))
            bearing = math.atan2(target[1] - y, target[0] - x)
            step = self.p["sidestep_m"] * (1.0 if self.retries == 2 else -1.0)
            self.sidestep = (x - step * math.sin(bearing), y + step * math.cos(bearing))
            self.phase, self.phase_since = "sidestep", time.monotonic()
            self.controller.reset()
        else:
            self._start_pointing(keep_retries=True)

    def _request_capture(self):
        self.phase, self.phase_since = "capture", time.monotonic()
        # sightings of images stamped from now on belong to this attempt (the base is stopped
        # and the servo on target); the capture stamps its pair after the request
        self.attempt_stamp = min(self.attempt_stamp, _stamp(self.get_clock().now().to_msg()))
        if not self.capture.service_is_ready():
            self.get_logger().warning("stereo/capture not available", throttle_duration_sec=5.0)
            self.capture_future = None
            return
        self.capture_future = self.capture.call_async(Trigger.Request())

    def _advance(self):
        self.index += 1
        self.aim_point = None
        self.phase, self.phase_since = "drive", time.monotonic()
        self.route, self.replans = None, 0
        if self.index >= len(self.waypoints) and not self._add_makeup_view():
            self._finish()
        self._publish_status()

    def _add_makeup_view(self):
        """At the end of a busy trajectory: append one more view of a landmark of the cluster
        that has no fused observation yet (all its planned views failed), from another
        waypoint of the trajectory at a planned viewing range. Returns whether one was added."""
        if not self.p["makeup_views"] or self.task is None or self.task.mode != NavigationTask.MODE_BUSY:
            return False
        cluster = self.clusters.get(int(self.task.cluster_id))
        if cluster is None or self.pose is None:
            return False
        plan = slice(0, self.planned)
        ranges = planned_view_ranges(self.waypoints[plan], self.observe[plan], self.targets[plan], self.estimates)
        for lid in (int(i) for i in cluster.landmark_ids):
            if self.counts.get(lid, 0) > 0 or lid in self.makeup_done or lid not in self.estimates:
                continue
            self.makeup_done.add(lid)
            k = makeup_waypoint(self.waypoints[plan], self.estimates[lid], ranges,
                                self.failed_views.get(lid, set()), self.pose)
            if k is None:
                self.get_logger().warning(f"landmark {lid} has no fused observation and no other waypoint of the "
                                          "trajectory views it at a planned range; no make-up view")
                continue
            self.get_logger().info(f"landmark {lid} has no fused observation after its planned views; "
                                   f"one more view from waypoint {k}")
            self.waypoints = np.vstack([self.waypoints, self.waypoints[k]])
            self.observe = np.append(self.observe, True)
            self.targets = np.append(self.targets, lid)
            return True
        return False

    def _finish(self):
        if not self.finished:
            self.finished = True
            self._stop()
            self.get_logger().info(f"task {self.task.sequence} finished")
            self._publish_status()

    def _progress(self):
        if self.task is None or len(self.waypoints) == 0:
            return 0.0
        if self.task.mode == NavigationTask.MODE_BUSY:
            seg = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
            return float(seg[: max(0, self.index - 1)].sum()) if self.index < len(self.waypoints) else self.length
        if self.pose is None:
            return 0.0
        return float(math.dist(self.pose[:2], self.waypoints[-1]))

    def _publish_status(self):
        if self.pose is None:
            # nothing to report before the first motion-capture pose: a position of (0, 0)
            # would put a phantom robot in every teammate's obstacle list (and the robot
            # is not ready before it has a pose anyway)
            return
        m = TaskStatus()
        m.header.stamp = self.get_clock().now().to_msg()
        m.header.frame_id = self.p["map_frame"]
        m.robot_id = self.p["robot_id"]
        if self.task is not None:
            m.task_sequence = self.task.sequence
            m.mode = self.task.mode
            m.cluster_id = self.task.cluster_id
            m.entry_index = self.task.entry_index
        else:
            m.mode = NavigationTask.MODE_TRANSIT
            m.cluster_id = -1
        m.progress_m = self._progress()
        m.length_m = float(self.length)
        m.waypoint_index = int(min(self.index, max(0, len(self.waypoints) - 1)))
        m.n_waypoints = int(len(self.waypoints))
        busy_obs = self.phase in ("point", "capture", "verify", "sidestep") and self.index < len(self.targets)
        m.observing_landmark = int(self.targets[self.index]) if busy_obs else -1
        m.finished = bool(self.finished)
        if self.pose is not None:
            m.position.x, m.position.y = float(self.pose[0]), float(self.pose[1])
        m.distance_m = float(self.odometer.distance)
        m.ready = bool(self.ready())
        self.status_pub.publish(m)

    def on_process_exit(self):
        try:
            self._stop()
        except Exception:
            pass


def main(args=None):
    return run_node(Navigator, args)
