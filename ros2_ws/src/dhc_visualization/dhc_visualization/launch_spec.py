"""How launchers start ``foxglove_bridge`` and ``mission_markers`` (team file ``foxglove``, launch files)."""

#: Per-robot topics the bridge advertises at start: (suffix, type, latched).
ROBOT_TOPICS = (
    ("odom", "nav_msgs/msg/Odometry", False),
    ("mocap/pose", "geometry_msgs/msg/PoseStamped", False),
    ("joint_states", "sensor_msgs/msg/JointState", False),
    ("stereo/left/image_raw", "sensor_msgs/msg/Image", False),
    ("stereo/right/image_raw", "sensor_msgs/msg/Image", False),
    ("stereo/left/camera_info", "sensor_msgs/msg/CameraInfo", False),
    ("stereo/right/camera_info", "sensor_msgs/msg/CameraInfo", False),
    ("landmarks/observations", "dhc_interfaces/msg/StereoObservation", False),
    ("landmarks/estimates", "dhc_interfaces/msg/LandmarkEstimateArray", False),
    ("task_status", "dhc_interfaces/msg/TaskStatus", False),
    ("auction/task", "dhc_interfaces/msg/NavigationTask", True),
    ("cmd_vel", "geometry_msgs/msg/Twist", False),
)
#: Team-wide topics: (topic, type, latched).
TEAM_TOPICS = (
    ("/mission/markers", "visualization_msgs/msg/MarkerArray", True),
    ("/tf", "tf2_msgs/msg/TFMessage", False),
    ("/tf_static", "tf2_msgs/msg/TFMessage", True),      # every robot's static frames, merged
    ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", False),
)
#: Only with fake hardware.
FAKE_TOPICS = (
    ("/fake_world/landmarks", "dhc_interfaces/msg/LandmarkEstimateArray", True),
)


def bridge_topics(robot_names, fake=False):
    """``expected_topics`` entries (``"TOPIC TYPE [latched]"``) of a team's topics."""
    rows = [(f"/{r}/{suffix}", t, latched) for r in robot_names for suffix, t, latched in ROBOT_TOPICS]
    rows += list(TEAM_TOPICS) + (list(FAKE_TOPICS) if fake else [])
    return [f"{topic} {t}" + (" latched" if latched else "") for topic, t, latched in rows]


def bridge_parameters(robot_names, fake=False, host="127.0.0.1", port=8765):
    """``foxglove_bridge`` parameters for a team: every team topic advertised at start."""
    return {"host": str(host), "port": int(port), "expected_topics": bridge_topics(robot_names, fake)}
