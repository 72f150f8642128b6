"""How launchers start ``bag_recorder`` (shared by the ROS launch files and dhc_launch)."""
import pathlib
import time

#: (package, executable) of the recorder node.
RECORDER_NODE = ("dhc_recorder", "bag_recorder")
#: Topics not worth recording: parameter change events of every node, and the fake world's
#: ground truth of each robot's base and pan (100 messages/s per robot, used only by the
#: fake cameras; a replay takes mocap/pose and joint_states, as the robot's nodes do).
DEFAULT_EXCLUDE = ("^/parameter_events$", "/fake/(base|pan)_truth$")


#: Per-robot topics whose first messages matter for dhc-replay: (suffix, type, latched).
ROBOT_TOPICS = (
    ("landmarks/observations", "dhc_interfaces/msg/StereoObservation", False),
    ("landmarks/estimates", "dhc_interfaces/msg/LandmarkEstimateArray", False),
    ("landmarks/pair_decisions", "dhc_interfaces/msg/PairDecision", False),
    ("stereo/left/image_raw", "sensor_msgs/msg/Image", False),
    ("stereo/right/image_raw", "sensor_msgs/msg/Image", False),
    ("mocap/pose", "geometry_msgs/msg/PoseStamped", False),
    ("joint_states", "sensor_msgs/msg/JointState", False),
    ("task_status", "dhc_interfaces/msg/TaskStatus", False),
    ("auction/task", "dhc_interfaces/msg/NavigationTask", True),
)


def robot_topics(robot_names):
    """``expected_topics`` entries (``"TOPIC TYPE [latched]"``) of the robots' key topics."""
    return [f"/{r}/{suffix} {msgtype}" + (" latched" if latched else "")
            for r in robot_names for suffix, msgtype, latched in ROBOT_TOPICS]


def recorder_parameters(run_dir, bag_name="bag", topics=(), exclude=DEFAULT_EXCLUDE, timestamp=False,
                        robot_names=()):
    """``bag_recorder`` parameters that record into ``RUN_DIR/<bag_name>``.

    ``dhc-replay RUN_DIR/<bag_name>`` then finds the run's node parameters in
    ``RUN_DIR/params``. With ``timestamp`` the bag name gets ``_YYYYmmdd-HHMMSS``
    appended (launch files restarted with the same run directory never collide: the
    recorder refuses to overwrite a bag). The key topics of ``robot_names``
    (:func:`robot_topics`) are subscribed when the recorder starts, so the first
    observations of a robot are recorded even if they come right after its nodes start.

    Returns
    -------
    dict
    """
    name = f"{bag_name}_{time.strftime('%Y%m%d-%H%M%S')}" if timestamp else bag_name
    return {
        "output_dir": str(pathlib.Path(run_dir) / name),
        "topics": [str(t) for t in topics] or [""],
        "exclude": [str(e) for e in exclude] or [""],
        "storage": "mcap",
        "max_queue": 5000,
        "flush_period_s": 1.0,
        "expected_topics": robot_topics(robot_names) or [""],
    }
