"""dhc_ros_util.pose_frames.PoseFrameFilter and dhc_ros_util.qos: accepted frames, the
rate-limited warning, and the QoS profiles' policies."""
import types

import pytest


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def pose(frame):
    return types.SimpleNamespace(header=types.SimpleNamespace(frame_id=frame))


def test_configured_frames_are_accepted_others_dropped_with_a_rate_limited_warning():
    from dhc_ros_util import PoseFrameFilter
    now = [100.0]
    log = Logger()
    f = PoseFrameFilter(log, ["map", "world", ""], warn_period_s=5.0, clock=lambda: now[0])
    assert f.frames == ("map", "world")                       # empty entries ignored
    assert f.accept(pose("map")) and f.accept(pose("world"))
    assert not f.accept(pose("odom"))
    assert len(log.lines) == 1 and "'odom'" in log.lines[0] and "dropped 1 pose" in log.lines[0]
    for _ in range(99):                                        # 100 Hz for ~1 s: no new warning
        now[0] += 0.01
        assert not f.accept(pose("odom"))
    assert len(log.lines) == 1
    assert not f.accept(pose(""))                              # no frame at all is not the map frame
    now[0] = 105.0
    assert not f.accept(pose("odom"))
    assert len(log.lines) == 2 and "dropped 101 pose(s)" in log.lines[1]
    assert f.rejected == 102
    assert f.accept(pose("world")) and f.rejected == 102


def test_no_frame_is_a_configuration_error():
    from dhc_ros_util import PoseFrameFilter
    with pytest.raises(ValueError, match="mocap_frame_ids"):
        PoseFrameFilter(Logger(), [""])


def test_sensor_profile_is_best_effort_and_the_others_reliable():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from dhc_ros_util import IMAGES, LATCHED, RELIABLE, SENSOR, sensor_qos
    assert (SENSOR.reliability, SENSOR.durability, SENSOR.history, SENSOR.depth) == \
        (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE, HistoryPolicy.KEEP_LAST, 10)
    assert (RELIABLE.reliability, RELIABLE.depth) == (ReliabilityPolicy.RELIABLE, 10)
    assert (LATCHED.reliability, LATCHED.durability, LATCHED.depth) == \
        (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL, 1)
    assert (IMAGES.reliability, IMAGES.depth) == (ReliabilityPolicy.RELIABLE, 5)
    q = sensor_qos("reliable", 3)
    assert (q.reliability, q.depth, q.durability) == (ReliabilityPolicy.RELIABLE, 3, DurabilityPolicy.VOLATILE)
    assert sensor_qos("best_effort", 5).reliability == ReliabilityPolicy.BEST_EFFORT
    with pytest.raises(ValueError, match="image_reliability: 'lossy'"):
        sensor_qos("lossy", 5, "image_reliability")
    with pytest.raises(ValueError, match="at least 1"):
        sensor_qos("reliable", 0)
