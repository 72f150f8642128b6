"""The QoS profiles of the dhc nodes, in one place.

Which profile a topic uses, and why (the package READMEs list every topic's QoS):

* :data:`SENSOR` -- sensor inputs that come from outside the stack as often as from our
  own drivers (mocap poses, joint states, odometry). BEST_EFFORT, VOLATILE, keep last 10:
  a best-effort subscription matches best-effort publishers (vrpn_mocap,
  ``rclcpp::SensorDataQoS`` drivers) *and* reliable ones (our fake world and drivers);
  a RELIABLE subscription would match only reliable publishers. These streams are
  periodic (20-100 Hz) and only the newest samples matter, so a lost sample is replaced
  by the next one.
* :data:`SENSOR_BUFFERED` -- the same, with a history of 100 samples, for the inputs that
  ``triangulation_kf`` looks up by stamp (mocap/pose, joint_states); :data:`SENSOR_STREAM`
  -- the publishers of those recorded streams: RELIABLE, history 100. With a history of
  10, a subscriber whose executor stalls for 0.2 s under load loses samples (the reader
  history overwrites them), and so does a slow reliable reader (the recorder) when the
  writer's history overwrites unacknowledged ones: triangulation_kf then used a pose
  105 ms older than the image where the bag held newer ones, and the recorder missed
  samples the node had used, so replays of loaded missions differed by 1-3 mm.
* :data:`RELIABLE` -- commands, status and estimates (cmd_vel, pan/command, task_status,
  auction/state, landmarks/...): each message is an event the receiver must not miss.
* :data:`LATCHED` -- state a late joiner must get (the current task, the world's ground
  truth): RELIABLE + TRANSIENT_LOCAL, depth 1.
* :data:`IMAGES` -- our stereo pair: RELIABLE, depth 5, since losing one image of a pair
  loses the observation; :func:`sensor_qos` gives the best-effort variant for camera
  drivers that publish best effort (triangulation_kf's ``image_reliability``).

Ground truth of the fake world consumed by the fake hardware (``fake/base_truth``,
``fake/pan_truth``) stays RELIABLE: the fake cameras render at those exact stamps.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Latched: late joiners get the last message (tasks, bundles, ground truth).
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Reliable stream with a short queue (commands, status, estimates).
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Sensor inputs (mocap/pose, joint_states, odom): best effort, so that both best-effort and
#: reliable publishers match.
SENSOR = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
#: Sensor inputs looked up by stamp (triangulation_kf's mocap/pose and joint_states):
#: best effort with a history of 100 samples (2 s at 50 Hz), so that a stalled executor loses none.
SENSOR_BUFFERED = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
#: Publishers of recorded sensor streams (mocap/pose, joint_states): reliable, history 100,
#: so that a slow reliable reader (the recorder) gets every sample.
SENSOR_STREAM = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: Our stereo pair: RELIABLE, depth 5 (a lost image loses the pair's observation).
IMAGES = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

#: Reliability names accepted by :func:`sensor_qos` (as in ``ros2 topic echo --qos-reliability``).
RELIABILITIES = {"best_effort": ReliabilityPolicy.BEST_EFFORT, "reliable": ReliabilityPolicy.RELIABLE}


def sensor_qos(reliability="best_effort", depth=10, parameter="reliability"):
    """A VOLATILE keep-last profile with the named reliability.

    Parameters
    ----------
    reliability : {"best_effort", "reliable"}
    depth : int
        Queue depth [messages], at least 1.
    parameter : str
        Name of the parameter that gave ``reliability`` (used in the error message).

    Raises
    ------
    ValueError
        On an unknown reliability name or a depth below 1.
    """
    if reliability not in RELIABILITIES:
        raise ValueError(f"{parameter}: {reliability!r} is not one of {', '.join(RELIABILITIES)}")
    if int(depth) < 1:
        raise ValueError(f"queue depth must be at least 1, got {depth}")
    return QoSProfile(depth=int(depth), history=HistoryPolicy.KEEP_LAST, reliability=RELIABILITIES[reliability],
                      durability=DurabilityPolicy.VOLATILE)
