"""``mission_markers``: the mission as a visualization_msgs/MarkerArray on ``/mission/markers``.

For RViz (add a MarkerArray display, fixed frame ``map``) or Foxglove (3D panel). At
``rate`` Hz it publishes, in ``map_frame``:

* ``prior_mean`` / ``prior_cov``: every landmark's prior mean (grey ball) and its
  ``n_sigma`` covariance ellipsoid, from the policy bundle;
* ``estimate/<robot>`` / ``estimate_cov/<robot>``: each robot's current estimate (ball
  in the landmark's colour) and its ``n_sigma`` ellipsoid, from
  ``/<robot>/landmarks/estimates`` (landmarks with at least one observation);
  ``landmark_label``: id and total observation count;
* ``truth``: the fake world's ground truth (``/fake_world/landmarks``), small cubes;
* ``cluster`` / ``cluster_label``: the convex hull of each cluster's prior means
  (padded by ``cluster_padding_m``) and its id;
* ``path`` / ``robot``: each robot's driven path and current pose from ``/<robot>/mocap/pose``;
* ``task`` / ``task_label``: the current task (``/<robot>/task_status``, else
  ``/<robot>/auction/task``): a line from the robot to the transit / depot target, or the
  bundle trajectory ξ_{p,j} of a busy task from the current waypoint on.

Markers that disappear (task done, robot gone) are deleted. Invalid inputs (NaN
positions, non-PSD covariances, unknown clusters) are skipped with a throttled warning.
"""
import math

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

from dhc_interfaces.msg import LandmarkEstimateArray, NavigationTask, TaskStatus
from dhc_ros_util import DEFAULT_MOCAP_FRAME_IDS, LATCHED, RELIABLE, SENSOR, PoseFrameFilter, declare_parameters, run_node
from dhc_visualization import markers as mk
from dhc_visualization.marker_geometry import PathRecorder

PARAMETERS = {
    "robot_names": ([""], "robots to show; [''] = every robot found on the graph (a published /<robot>/mocap/pose)"),
    "bundle_path": ("", "policy bundle (priors and clusters); '' = estimates, paths and tasks only"),
    "rate": (2.0, "MarkerArray publication rate [Hz]", {"range": (0.01, 100.0)}),
    "map_frame": ("map", "frame id of every marker"),
    "n_sigma": (3.0, "covariance ellipsoids at this many standard deviations [-]",
                {"range": (0.1, 10.0), "dynamic": True}),
    "cluster_padding_m": (0.15, "cluster outline drawn this far outside the landmarks [m]",
                          {"range": (0.0, 10.0), "dynamic": True}),
    "path_min_step_m": (0.01, "path points at least this far apart [m]", {"range": (0.0, 10.0)}),
    "path_max_points": (2000, "path points kept per robot (older half thinned when full)", {"range": (2, 10000000)}),
    "show_truth": (True, "show /fake_world/landmarks (ground truth of fake-hardware runs)"),
    "mocap_frame_ids": (list(DEFAULT_MOCAP_FRAME_IDS), "frame ids of mocap/pose taken as the map frame (vrpn_mocap "
                        "stamps 'world'); poses in any other frame are dropped with a rate-limited warning"),
}

_MODE_NAMES = {NavigationTask.MODE_BUSY: "busy", NavigationTask.MODE_TRANSIT: "transit",
               NavigationTask.MODE_DEPOT: "depot", NavigationTask.MODE_DONE: "done"}


def _yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class MissionMarkers(Node):
    """Collects the mission state and publishes it as markers (see the module docstring)."""

    def __init__(self):
        super().__init__("mission_markers")
        self.p = declare_parameters(self, PARAMETERS)
        self.frame = self.p["map_frame"]
        self.pose_frames = PoseFrameFilter(self.get_logger(), self.p["mocap_frame_ids"])
        self.landmarks, self.clusters = self._load_bundle(self.p["bundle_path"])
        self.robots = []              # names, in colour order
        self.poses = {}               # robot -> (x, y, yaw)
        self.paths = {}               # robot -> PathRecorder
        self.estimates = {}           # robot -> {id: (color, mean (3,), cov (9,), n)}
        self.status = {}              # robot -> TaskStatus
        self.tasks = {}               # robot -> NavigationTask
        self.truth = {}               # id -> (color, (x, y, z))
        self.published = set()        # (ns, id) currently shown
        self.pub = self.create_publisher(MarkerArray, "/mission/markers", LATCHED)
        if self.p["show_truth"]:
            self.create_subscription(LandmarkEstimateArray, "/fake_world/landmarks", self._on_truth, LATCHED)
        self.auto = not [r for r in self.p["robot_names"] if r]
        for r in self.p["robot_names"]:
            if r:
                self._add_robot(r)
        self.create_timer(1.0 / float(self.p["rate"]), self._tick)

    # ------------------------------------------------------------------ inputs
    def _load_bundle(self, path):
        """``({id: (color, mean, cov)}, [(cluster id, landmark ids, trajectories)])`` of the bundle."""
        if not path:
            return {}, []
        try:
            from planner_core.bundle import load_bundle
            bundle = load_bundle(path)
        except Exception as exc:  # BundleError, missing planner_core: show what we can
            self.get_logger().error(f"bundle {path}: {exc}; showing estimates, paths and tasks only")
            return {}, []
        lm = bundle.landmarks
        landmarks = {int(i): (str(c), [float(v) for v in m], [float(v) for v in cov.ravel()])
                     for i, c, m, cov in zip(lm.ids, lm.colors, lm.means, lm.covariances)}
        clusters = [(int(c.id), [int(i) for i in c.landmark_ids], c.trajectories) for c in bundle.clusters]
        self.get_logger().info(f"bundle {path}: {len(landmarks)} landmarks, {len(clusters)} clusters")
        return landmarks, clusters

    def _add_robot(self, name):
        if name in self.robots:
            return
        self.robots.append(name)
        self.paths[name] = PathRecorder(self.p["path_min_step_m"], int(self.p["path_max_points"]))
        ns = f"/{name}"
        self.create_subscription(PoseStamped, f"{ns}/mocap/pose", lambda m, r=name: self._on_pose(r, m), SENSOR)
        self.create_subscription(LandmarkEstimateArray, f"{ns}/landmarks/estimates",
                                 lambda m, r=name: self._on_estimates(r, m), RELIABLE)
        self.create_subscription(TaskStatus, f"{ns}/task_status", lambda m, r=name: self.status.__setitem__(r, m),
                                 RELIABLE)
        self.create_subscription(NavigationTask, f"{ns}/auction/task", lambda m, r=name: self.tasks.__setitem__(r, m),
                                 LATCHED)
        self.get_logger().info(f"showing robot {name}")

    def _discover(self):
        for topic, _ in self.get_topic_names_and_types():
            parts = topic.strip("/").split("/")
            if len(parts) == 3 and parts[1:] == ["mocap", "pose"] and parts[0] not in self.robots \
                    and self.get_publishers_info_by_topic(topic):
                self._add_robot(parts[0])

    def _warn(self, text):
        self.get_logger().warning(text, throttle_duration_sec=5.0)

    def _on_pose(self, robot, msg):
        if not self.pose_frames.accept(msg):
            return
        p = msg.pose.position
        yaw = _yaw(msg.pose.orientation)
        if not all(math.isfinite(v) for v in (p.x, p.y, yaw)):
            self._warn(f"{robot}: non-finite mocap pose ignored")
            return
        self.poses[robot] = (p.x, p.y, yaw)
        self.paths[robot].add(p.x, p.y, 0.02)

    def _on_estimates(self, robot, msg):
        table = {}
        for e in msg.estimates:
            table[int(e.landmark_id)] = (str(e.color), (e.position.x, e.position.y, e.position.z),
                                         list(e.covariance), int(e.n_observations))
        self.estimates[robot] = table

    def _on_truth(self, msg):
        self.truth = {int(e.landmark_id): (str(e.color), (e.position.x, e.position.y, e.position.z))
                      for e in msg.estimates}

    # ------------------------------------------------------------------ output
    def build(self, stamp):
        """Every current marker (list of visualization_msgs/Marker)."""
        f, out = self.frame, []
        n_sigma = float(self.p["n_sigma"])
        for lid, (color, mean, cov) in sorted(self.landmarks.items()):
            out.append(mk.sphere(f, stamp, "prior_mean", lid, mean, 0.025, mk.GREY, 0.8))
            ell = mk.ellipsoid_marker(f, stamp, "prior_cov", lid, mean, cov, n_sigma, mk.GREY, 0.12)
            if ell is not None:
                out.append(ell)
        for lid, (color, pos) in sorted(self.truth.items()):
            m = mk.sphere(f, stamp, "truth", lid, pos, 0.02, mk.ball_rgb(color), 1.0)
            m.type = Marker.CUBE
            out.append(m)
        totals = {}
        for k, robot in enumerate(self.robots):
            for lid, (color, mean, cov, n) in sorted(self.estimates.get(robot, {}).items()):
                if n <= 0:
                    continue
                if not all(math.isfinite(v) for v in mean):
                    self._warn(f"{robot}: non-finite estimate of landmark {lid} not shown")
                    continue
                prev = totals.get(lid)
                totals[lid] = (mean, n) if prev is None else (prev[0], prev[1] + n)
                out.append(mk.sphere(f, stamp, f"estimate/{robot}", lid, mean, 0.03, mk.ball_rgb(color)))
                ell = mk.ellipsoid_marker(f, stamp, f"estimate_cov/{robot}", lid, mean, cov, n_sigma,
                                          mk.robot_rgb(k), 0.35)
                if ell is None:
                    self._warn(f"{robot}: covariance of landmark {lid} is not a valid covariance; no ellipsoid")
                else:
                    out.append(ell)
        for lid in sorted(set(self.landmarks) | set(totals)):
            pos = totals[lid][0] if lid in totals else self.landmarks[lid][1]
            label = f"{lid}" + (f" ({totals[lid][1]} obs)" if lid in totals else "")
            out.append(mk.text(f, stamp, "landmark_label", lid, (pos[0], pos[1], pos[2] + 0.08), label))
        for cid, ids, _ in self.clusters:
            xy = [self.landmarks[i][1][:2] for i in ids if i in self.landmarks]
            if not xy:
                continue
            out.append(mk.cluster_outline(f, stamp, cid, xy, self.p["cluster_padding_m"]))
            cx, cy = (sum(p[0] for p in xy) / len(xy), sum(p[1] for p in xy) / len(xy))
            out.append(mk.text(f, stamp, "cluster_label", cid, (cx, cy, 0.35), f"cluster {cid}", 0.08,
                               (0.9, 0.9, 0.2)))
        for k, robot in enumerate(self.robots):
            rgb = mk.robot_rgb(k)
            path = self.paths[robot].points
            if len(path) >= 2:
                out.append(mk.polyline(f, stamp, "path", k, path, rgb, width=0.012))
            if robot in self.poses:
                out.append(mk.robot_arrow(f, stamp, k, *self.poses[robot], rgb))
            out.extend(self._task_markers(stamp, k, robot, rgb))
        return out

    def _task_markers(self, stamp, k, robot, rgb):
        f = self.frame
        st, task = self.status.get(robot), self.tasks.get(robot)
        src = st if st is not None else task
        if src is None or src.mode == NavigationTask.MODE_DONE or (st is not None and st.finished):
            return []
        here = self.poses.get(robot)
        if here is None and st is not None:
            here = (st.position.x, st.position.y, 0.0)
        if here is None:
            return []
        start = (here[0], here[1], 0.03)
        label = f"{robot}: {_MODE_NAMES.get(src.mode, src.mode)}"
        if src.mode == NavigationTask.MODE_BUSY:
            traj = self._trajectory(src.cluster_id, src.entry_index)
            if traj is None:
                self._warn(f"{robot}: busy on unknown cluster {src.cluster_id} entry {src.entry_index}")
                return []
            wp = [(float(p[0]), float(p[1]), 0.03) for p in traj.waypoints]
            i = min(int(st.waypoint_index), len(wp) - 1) if st is not None else 0
            pts = [start] + wp[i:]
            label += f" cluster {src.cluster_id}"
        else:
            target = task.target if task is not None and (st is None or task.sequence == st.task_sequence) \
                else None
            if target is None:
                return []
            if not all(math.isfinite(v) for v in (target.x, target.y)):
                self._warn(f"{robot}: non-finite task target ignored")
                return []
            pts = [start, (target.x, target.y, 0.03)]
        return [mk.polyline(f, stamp, "task", k, pts, rgb, width=0.008, alpha=0.8),
                mk.text(f, stamp, "task_label", k, (here[0], here[1], 0.3), label, 0.06, rgb)]

    def _trajectory(self, cluster_id, entry_index):
        for cid, _, trajs in self.clusters:
            if cid == int(cluster_id) and 0 <= int(entry_index) < len(trajs):
                return trajs[int(entry_index)]
        return None

    def _tick(self):
        if self.auto:
            self._discover()
        stamp = self.get_clock().now().to_msg()
        current = self.build(stamp)
        keys = {(m.ns, m.id) for m in current}
        gone = [mk.delete(self.frame, stamp, ns, mid) for ns, mid in sorted(self.published - keys)]
        self.published = keys
        self.pub.publish(MarkerArray(markers=gone + current))


def main(args=None):
    return run_node(MissionMarkers, args, threads=1)
