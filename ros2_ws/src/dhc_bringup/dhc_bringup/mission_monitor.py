"""The mission monitor: what ``dhc-mission`` hears of every robot (ROS side).

Completion is derived only from state that every robot repeats, so that no single lost or
late message can change the verdict:

* ``/<robot>/auction/state`` (dhc_interfaces/AuctionState, every communication round):
  the ``sensed`` set (clusters known completed; monotone) and ``completed`` (clusters the
  sender itself declared, cumulative). A cluster is sensed once any robot lists it in
  ``sensed``; the robots that sensed it are those whose ``completed`` lists it. ``mode``
  ``done`` is the auction's own end state.
* ``/<robot>/task_status`` (dhc_interfaces/TaskStatus, 5 Hz): the navigator's mode, its
  position (the robot's path) and the distance driven; a robot is done when its auction
  says ``done`` with every cluster sensed *and* its navigator executes ``MODE_DONE``.

The estimates (``landmarks/estimates``, after every update and at 1 Hz, cumulative) and
the count of observations are kept for the report.
"""
import threading
import time

import numpy as np


class MissionMonitor:
    """Collects the auction state, task status, estimates and observations of every robot.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to subscribe with (the caller spins it).
    robot_names : list of str
    cluster_ids : iterable of int
        Every cluster of the bundle.
    """

    def __init__(self, node, robot_names, cluster_ids):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from dhc_interfaces.msg import AuctionState, LandmarkEstimateArray, StereoObservation, TaskStatus
        self.node = node
        self.lock = threading.Lock()
        self.robots = list(robot_names)
        self.cluster_ids = {int(c) for c in cluster_ids}
        self.status = {}                       # robot -> last TaskStatus
        self.auction = {}                      # robot -> last AuctionState
        self.sensed = set()                    # union of every robot's 'sensed'
        self.completed_by = {r: [] for r in self.robots}   # robot -> clusters it declared, in order
        self.estimates = {}                    # robot -> {landmark_id: (mean, cov, n, observers)}
        self.history = {r: [] for r in self.robots}   # (t, landmark, n_obs_of_robot, mean)
        self.paths = {r: [] for r in self.robots}     # (t, x, y)
        self.observations = {r: 0 for r in self.robots}
        self.first_task_time = None            # monotonic time the first auction round was heard
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        for r in self.robots:
            node.create_subscription(AuctionState, f"/{r}/auction/state",
                                     lambda m, r=r: self._on_auction(r, m), qos)
            node.create_subscription(TaskStatus, f"/{r}/task_status",
                                     lambda m, r=r: self._on_status(r, m), qos)
            node.create_subscription(LandmarkEstimateArray, f"/{r}/landmarks/estimates",
                                     lambda m, r=r: self._on_estimates(r, m), qos)
            node.create_subscription(StereoObservation, f"/{r}/landmarks/observations",
                                     lambda m, r=r: self._on_observation(r, m), qos)

    # callbacks ----------------------------------------------------------------------------
    def _on_auction(self, robot, msg):
        with self.lock:
            if self.first_task_time is None:
                self.first_task_time = time.monotonic()
            self.auction[robot] = msg
            self.sensed.update(int(c) for c in msg.sensed if int(c) in self.cluster_ids)
            done = self.completed_by[robot]
            for c in msg.completed:     # cumulative: extend by what is new, keep the order
                if int(c) not in done and int(c) in self.cluster_ids:
                    done.append(int(c))
                    self.sensed.add(int(c))

    def _on_status(self, robot, msg):
        with self.lock:
            self.status[robot] = msg
            path = self.paths[robot]
            p = (time.monotonic(), msg.position.x, msg.position.y)
            if not path or abs(path[-1][1] - p[1]) + abs(path[-1][2] - p[2]) > 0.005:
                path.append(p)

    def _on_estimates(self, robot, msg):
        with self.lock:
            table = self.estimates.setdefault(robot, {})
            for e in msg.estimates:
                mean = np.array([e.position.x, e.position.y, e.position.z])
                cov = np.array(e.covariance, dtype=float).reshape(3, 3)
                prev = table.get(e.landmark_id)
                if prev is None or prev[2] != e.n_observations:
                    self.history[robot].append((time.monotonic(), int(e.landmark_id),
                                                int(e.n_observations), mean.copy()))
                table[e.landmark_id] = (mean, cov, int(e.n_observations), list(e.observers))

    def _on_observation(self, robot, msg):
        with self.lock:
            self.observations[robot] += 1

    # queries ------------------------------------------------------------------------------
    def all_sensed(self):
        """Whether every cluster is known sensed."""
        with self.lock:
            return self.cluster_ids <= self.sensed

    def sensed_by(self):
        """``{cluster: [robots that declared it completed]}`` for every cluster."""
        with self.lock:
            out = {c: [] for c in sorted(self.cluster_ids)}
            for r in self.robots:
                for c in self.completed_by[r]:
                    out[c].append(r)
            return out

    def done_robots(self):
        """Robots whose auction is over (``done``, every cluster sensed) and whose navigator stopped."""
        from dhc_interfaces.msg import NavigationTask
        with self.lock:
            out = set()
            for r, a in self.auction.items():
                st = self.status.get(r)
                if (a.mode == "done" and self.cluster_ids <= {int(c) for c in a.sensed}
                        and st is not None and st.mode == NavigationTask.MODE_DONE and st.finished):
                    out.add(r)
            return out

    def distance_per_robot(self):
        """Distance driven per robot, m (the navigator's count of commanded motion)."""
        with self.lock:
            return {r: float(m.distance_m) for r, m in self.status.items()}
