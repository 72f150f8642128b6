"""``auction_coordinator``: one robot's side of the distributed cluster auction (paper §V-A).

Runs :class:`planner_core.auction.AuctionRobot` unchanged: every ``comm_period_s`` it
feeds the robot the teammates' ``/<mate>/auction/state`` messages received since the
last round and publishes the robot's own ``auction/state``; every ``step_period_s`` it
reports the robot's position (``mocap/pose``) and its progress along the current
trajectory (the navigator's ``task_status``) and turns the resulting phase into the
navigator's task on ``auction/task`` (latched dhc_interfaces/NavigationTask):

==========================  ======================================================
AuctionRobot phase          NavigationTask
==========================  ======================================================
transit / wait (cluster c)  MODE_TRANSIT to the entry point of c closest to the robot (eq. 14)
busy (cluster c, entry j)   MODE_BUSY: follow xi_{c,j} of the bundle (eq. 13)
depot                       MODE_DEPOT to the start position
done                        MODE_DONE
==========================  ======================================================

Start hand-shake: the auction does not start (no state published, no task sent) until
this robot's navigator reports ``ready`` in ``task_status`` (pose, pan angle, capture
service and filter heard), and then every teammate's navigator reports ready too, or
``team_start_timeout_s`` has passed (a teammate that never comes up must not block the
team). A busy trajectory counts as done only when the navigator reports the task
``finished`` (its observations included), never from the arc length alone, so the
navigator's finished status is always published before the robot moves on. Likewise a
transit or depot task counts as reached when the navigator reports it finished (or the
robot is within ``arrival_tolerance_m``): the navigator's tolerance and this node's view
of the position can differ, and a teammate standing on an entry point makes it
unreachable; the stopped robot must not wait for ever.

Senders beyond ``comm_range_m`` are ignored by the auction itself. A malformed
teammate message is rejected with a logged reason; the auction goes on. New bids are
also published as dhc_interfaces/Bid on ``auction/bids``.
"""
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from dhc_interfaces.msg import AuctionState, Bid, NavigationTask, TaskStatus
from dhc_ros_util import DEFAULT_MOCAP_FRAME_IDS, LATCHED, RELIABLE, SENSOR, PoseFrameFilter, declare_parameters, run_node

PARAMETERS = {
    "robot_id": ("r1", "this robot's name"),
    "team_names": ([""], "every robot of the team in team-file order; the index is the auction id (tie-break order)"),
    "teammates": ([""], "the other robots (whose auction/state this node listens to)"),
    "bundle_path": ("", "policy bundle directory"),
    "map_frame": ("map", "frame id of the positions in auction/state and auction/task (the motion-capture frame)"),
    "start_x": (0.0, "depot (start) position x in the map frame [m]", {"range": (-1000.0, 1000.0)}),
    "start_y": (0.0, "depot (start) position y in the map frame [m]", {"range": (-1000.0, 1000.0)}),
    "comm_range_m": (1500.0, "communication range Delta [m]: messages from farther senders are ignored",
                     {"range": (0.0, 1000000.0)}),
    "step_length_m": (0.05, "delta-l of eqs. 13-14 [m] (the navigator does the actual tracking)",
                      {"range": (0.001, 10.0)}),
    "release_timeout_s": (15.0, "a claim whose owner was not heard for this long becomes free again [s]",
                          {"range": (0.1, 3600.0)}),
    "start_rounds": (2, "rounds a robot holds its claim at the entry point before it starts sensing",
                     {"range": (1, 1000)}),
    "arrival_tolerance_m": (0.06, "distance at which an entry point / the depot counts as reached, "
                            "unless the navigator reports the task finished first [m]", {"range": (0.001, 10.0)}),
    "comm_period_s": (0.5, "communication round period [s]", {"range": (0.01, 60.0)}),
    "step_period_s": (0.2, "motion step period [s]", {"range": (0.01, 60.0)}),
    "team_start_timeout_s": (60.0, "once this robot is ready, wait at most this long for every teammate to "
                                   "report ready before starting the auction [s]", {"range": (0.0, 3600.0)}),
    "mocap_frame_ids": (list(DEFAULT_MOCAP_FRAME_IDS), "frame ids of mocap/pose taken as the map frame (vrpn_mocap "
                        "stamps 'world'); poses in any other frame are dropped with a rate-limited warning"),
}

_MODES = {"busy": NavigationTask.MODE_BUSY, "transit": NavigationTask.MODE_TRANSIT,
          "depot": NavigationTask.MODE_DEPOT, "done": NavigationTask.MODE_DONE}


def state_to_message(msg, index_of):
    """AuctionMessage of a received AuctionState (raises AuctionError / KeyError if malformed)."""
    from planner_core.auction_messages import AuctionMessage
    return AuctionMessage(
        sender=index_of[msg.robot_id], stamp=msg.stamp_s, position=[msg.position.x, msg.position.y],
        mode=msg.mode, current=msg.current, next_cluster=msg.next_cluster, bid=msg.bid,
        claim_clusters=list(msg.claim_clusters), claim_owners=list(msg.claim_owners),
        claim_bids=list(msg.claim_bids), claim_busy=list(msg.claim_busy),
        claim_stamps=list(msg.claim_stamps), sensed=list(msg.sensed))


def message_to_state(m, name, stamp, completed=(), frame="map"):
    """AuctionState of an outgoing AuctionMessage (``completed``: the clusters this robot declared;
    ``frame``: frame id of its positions)."""
    s = AuctionState()
    s.header.stamp = stamp
    s.header.frame_id = frame
    s.robot_id = name
    s.sender = m.sender
    s.stamp_s = float(m.stamp)
    s.position.x, s.position.y = float(m.position[0]), float(m.position[1])
    s.mode = m.mode
    s.current, s.next_cluster, s.bid = int(m.current), int(m.next_cluster), float(m.bid)
    s.claim_clusters = [int(v) for v in m.claim_clusters]
    s.claim_owners = [int(v) for v in m.claim_owners]
    s.claim_bids = [float(v) for v in m.claim_bids]
    s.claim_busy = [bool(v) for v in m.claim_busy]
    s.claim_stamps = [float(v) for v in m.claim_stamps]
    s.sensed = [int(v) for v in m.sensed]
    s.completed = [int(v) for v in completed]
    return s


class AuctionCoordinator(Node):
    """ROS wrapper of one :class:`planner_core.auction.AuctionRobot` (module docstring)."""

    def __init__(self):
        super().__init__("auction_coordinator")
        self.p = declare_parameters(self, PARAMETERS)
        from planner_core.auction import AuctionRobot
        from planner_core.bundle import load_bundle
        from planner_core.tasks import ClusterTask
        names = [n for n in self.p["team_names"] if n] or [self.p["robot_id"]]
        if self.p["robot_id"] not in names:
            raise ValueError(f"robot_id {self.p['robot_id']!r} is not in team_names {names}")
        self.index_of = {n: i for i, n in enumerate(names)}
        self.tasks = ClusterTask.from_bundle(load_bundle(self.p["bundle_path"]))
        self.by_id = {t.cluster_id: t for t in self.tasks}
        self.depot = np.array([self.p["start_x"], self.p["start_y"]])
        self.robot = AuctionRobot(self.index_of[self.p["robot_id"]], self.tasks, self.depot,
                                  comm_range=self.p["comm_range_m"], step_length=self.p["step_length_m"],
                                  release_timeout=self.p["release_timeout_s"],
                                  start_rounds=int(self.p["start_rounds"]),
                                  arrival_tolerance=self.p["arrival_tolerance_m"])
        self.inbox = []
        self.position = None
        self.status = None
        self.task_key = None
        self.sequence = 0
        self.last_arc = 0.0
        self.rejected = 0
        self.started = False
        self.ready_since = None                  # monotonic time this robot's navigator became ready
        self.mates_ready = set()
        self.state_pub = self.create_publisher(AuctionState, "auction/state", RELIABLE)
        self.task_pub = self.create_publisher(NavigationTask, "auction/task", LATCHED)
        self.bid_pub = self.create_publisher(Bid, "auction/bids", RELIABLE)
        self.pose_frames = PoseFrameFilter(self.get_logger(), self.p["mocap_frame_ids"])
        self.create_subscription(PoseStamped, "mocap/pose", self._on_pose, SENSOR)
        self.create_subscription(TaskStatus, "task_status", self._on_status, RELIABLE)
        self.mates = [m for m in self.p["teammates"] if m]
        for mate in self.mates:
            self.create_subscription(AuctionState, f"/{mate}/auction/state", self._on_state, RELIABLE)
            self.create_subscription(TaskStatus, f"/{mate}/task_status",
                                     lambda m, n=mate: self._on_mate_status(n, m), RELIABLE)
        self.create_timer(self.p["comm_period_s"], self._communicate)
        self.create_timer(self.p["step_period_s"], self._step)
        self.get_logger().info(f"auction over {len(self.tasks)} clusters, robot index {self.robot.robot_id}")

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_pose(self, msg):
        if not self.pose_frames.accept(msg):
            return
        self.position = np.array([msg.pose.position.x, msg.pose.position.y])

    def _on_status(self, msg):
        self.status = msg

    def _on_mate_status(self, mate, msg):
        if msg.ready:
            self.mates_ready.add(mate)

    def _check_start(self):
        """Start hand-shake (module docstring); True once the auction runs."""
        if self.started:
            return True
        if self.position is None or self.status is None or not self.status.ready:
            return False
        now = time.monotonic()
        if self.ready_since is None:
            self.ready_since = now
            self.get_logger().info("robot ready; waiting for the teammates" if self.mates else "robot ready")
        missing = sorted(set(self.mates) - self.mates_ready)
        if missing and now - self.ready_since < self.p["team_start_timeout_s"]:
            return False
        if missing:
            self.get_logger().warning(f"teammates {missing} not ready after {self.p['team_start_timeout_s']} s; "
                                      "starting without them")
        self.started = True
        self.get_logger().info("auction started")
        return True

    def _on_state(self, msg):
        from planner_core.errors import AuctionError
        if msg.robot_id in self.index_of:
            self.mates_ready.add(msg.robot_id)     # a teammate that bids is up
        try:
            self.inbox.append(state_to_message(msg, self.index_of))
        except (AuctionError, KeyError, ValueError, IndexError) as exc:
            self.rejected += 1
            self.get_logger().warning(f"auction message from {msg.robot_id!r} rejected: {exc}",
                                      throttle_duration_sec=2.0)

    def _communicate(self):
        if not self._check_start():
            self.inbox = []                       # nothing of the auction before it starts
            return
        inbox, self.inbox = self.inbox, []
        for m in self.robot.communicate(self._now(), inbox):
            self.state_pub.publish(message_to_state(m, self.p["robot_id"], self.get_clock().now().to_msg(),
                                                    self.robot.completed, self.p["map_frame"]))
        self._handle_events(self.robot.pop_events())

    def _progress(self):
        """``(arc length, finished)`` the navigator reports on the current busy task, or None.

        The arc length is clamped to ``[0, L]``; ``finished`` is the navigator's own word that
        it executed the whole trajectory, observations included.
        """
        st, cur = self.status, self.robot.current_cluster
        if self.robot.phase != "busy" or st is None or cur is None or st.mode != NavigationTask.MODE_BUSY \
                or st.cluster_id != cur or self.task_key is None or st.task_sequence != self.sequence:
            return None
        traj = next((t for t in self.by_id[cur].trajectories if t.entry_index == st.entry_index), None)
        if traj is None:
            return None
        if st.finished:
            return traj.length, True
        return min(max(st.progress_m, 0.0), traj.length), False

    def _at_target(self):
        """Whether the navigator reports the current transit / depot task finished (it
        stopped at the target, or as close as a teammate standing on it lets it)."""
        st, key = self.status, self.task_key
        if st is None or key is None or st.task_sequence != self.sequence or not st.finished:
            return False
        return key[0] in (NavigationTask.MODE_TRANSIT, NavigationTask.MODE_DEPOT) and st.mode == key[0]

    def _step(self):
        if not self.started or self.position is None:
            return
        arc, finished = None, None
        if self.robot.phase == "busy":
            reported = self._progress()
            if reported is not None:
                self.last_arc, finished = reported
            arc = self.last_arc               # the robot's real progress, never a guess
            finished = bool(finished)         # done only on the navigator's word
        cmd = self.robot.step(self._now(), self.position, arc, path_finished=finished,
                              at_target=self._at_target())
        self._handle_events(cmd.events)
        self._publish_task(cmd)

    def _publish_task(self, cmd):
        mode = _MODES[cmd.mode]
        target = None
        if mode == NavigationTask.MODE_TRANSIT and cmd.cluster >= 0:
            entries = self.by_id[cmd.cluster].entry_points
            j = int(np.argmin(np.linalg.norm(entries - self.position[None, :], axis=1)))
            target = entries[j]
            key = (mode, cmd.cluster, j)
        elif mode == NavigationTask.MODE_BUSY:
            key = (mode, cmd.cluster, cmd.entry_index)
        elif mode == NavigationTask.MODE_DEPOT:
            target, key = self.depot, (mode,)
        elif mode == NavigationTask.MODE_DONE:
            key = (mode,)
        else:                                   # transit with nothing selected yet: hold
            return
        if key == self.task_key:
            return
        self.task_key = key
        self.sequence += 1
        self.last_arc = 0.0
        t = NavigationTask()
        t.header.stamp = self.get_clock().now().to_msg()
        t.header.frame_id = self.p["map_frame"]
        t.sequence = self.sequence
        t.mode = mode
        t.cluster_id = int(cmd.cluster)
        t.entry_index = int(cmd.entry_index) if mode == NavigationTask.MODE_BUSY else -1
        if target is not None:
            t.target.x, t.target.y = float(target[0]), float(target[1])
        self.task_pub.publish(t)
        self.get_logger().info(f"task {self.sequence}: {cmd.mode} cluster {cmd.cluster} entry {t.entry_index}")

    def _handle_events(self, events):
        for ev in events:
            self.get_logger().info(f"auction event: {ev.kind} cluster {ev.cluster}"
                                   f"{' other ' + str(ev.other) if ev.other >= 0 else ''}"
                                   f"{' ' + ev.detail if ev.detail else ''}")
            if ev.kind == "selected":
                b = Bid()
                b.stamp = self.get_clock().now().to_msg()
                b.robot_id = self.p["robot_id"]
                b.cluster_id = int(ev.cluster)
                b.bid = float(ev.bid)
                b.position.x, b.position.y = float(self.position[0]), float(self.position[1])
                self.bid_pub.publish(b)


def main(args=None):
    return run_node(AuctionCoordinator, args, threads=1)
