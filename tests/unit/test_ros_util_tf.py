"""dhc_ros_util.tf: quaternions, planar poses, map -> odom from motion capture and odometry."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dhc_ros_util.tf import (TF_QOS, TF_STATIC_LISTENER_QOS, TF_STATIC_QOS, FrameError, MapToOdom, compose_planar,
                             frame_id, invert_planar, matrix_from_quaternion, quaternion_from_matrix, transform_stamped)

angles = st.floats(-math.pi, math.pi)


@settings(max_examples=100, deadline=None)
@given(rotvec=st.tuples(angles, angles, angles))
def test_quaternion_round_trip(rotvec):
    from scipy.spatial.transform import Rotation
    m = Rotation.from_rotvec(np.array(rotvec) / 2).as_matrix()
    q = quaternion_from_matrix(m)
    assert q[3] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
    np.testing.assert_allclose(matrix_from_quaternion(*q), m, atol=1e-9)
    ref = Rotation.from_matrix(m).as_quat()                      # scipy: (x, y, z, w)
    assert np.allclose(q, ref, atol=1e-9) or np.allclose(q, -ref, atol=1e-9)


def test_quaternion_rejects_non_rotations():
    with pytest.raises(FrameError):
        quaternion_from_matrix(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(FrameError):
        quaternion_from_matrix(np.full((3, 3), np.nan))
    with pytest.raises(FrameError):
        matrix_from_quaternion(0.0, 0.0, 0.0, 0.0)


def test_transform_stamped_fields():
    from builtin_interfaces.msg import Time
    t = transform_stamped("r1/odom", "r1/base_link", Time(sec=3, nanosec=5), translation=(1.0, 2.0, 0.0),
                          yaw=math.pi / 2)
    assert (t.header.frame_id, t.child_frame_id, t.header.stamp.sec) == ("r1/odom", "r1/base_link", 3)
    r = t.transform.rotation
    assert (r.x, r.y) == (0.0, 0.0) and r.z == pytest.approx(math.sqrt(0.5)) and r.w == pytest.approx(math.sqrt(0.5))
    with pytest.raises(FrameError):
        transform_stamped("a", "b", Time(), translation=(float("nan"), 0.0, 0.0))


def test_frame_ids():
    assert frame_id("r1/", "odom") == "r1/odom" and frame_id("", "map") == "map"
    for prefix, name in (("/r1/", "odom"), ("r1/", "")):
        with pytest.raises(FrameError):
            frame_id(prefix, name)


def test_tf_qos_is_tf2_ros():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    assert (TF_QOS.depth, TF_QOS.reliability, TF_QOS.durability) == (
        100, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    assert (TF_STATIC_QOS.depth, TF_STATIC_QOS.reliability, TF_STATIC_QOS.durability) == (
        1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    assert (TF_STATIC_LISTENER_QOS.depth, TF_STATIC_LISTENER_QOS.reliability, TF_STATIC_LISTENER_QOS.durability) == (
        100, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)


@settings(max_examples=100, deadline=None)
@given(a=st.tuples(st.floats(-10, 10), st.floats(-10, 10), angles),
       b=st.tuples(st.floats(-10, 10), st.floats(-10, 10), angles))
def test_planar_composition_and_inverse(a, b):
    ident = compose_planar(a, invert_planar(a))
    assert ident[0] == pytest.approx(0.0, abs=1e-9) and ident[1] == pytest.approx(0.0, abs=1e-9)
    assert math.sin(ident[2]) == pytest.approx(0.0, abs=1e-9) and math.cos(ident[2]) == pytest.approx(1.0)
    ab = compose_planar(a, b)
    back = compose_planar(invert_planar(a), ab)
    assert back[:2] == pytest.approx(b[:2], abs=1e-9)


def test_map_to_odom_absorbs_odometry_drift():
    """Robot driving at 0.2 m/s while its odometry drifts: map -> odom ∘ odom -> base_link
    reproduces the mocap pose at the mocap stamp, with odometry interpolated between samples."""
    est = MapToOdom(max_gap_s=0.1)
    origin = (1.0, -2.0, 0.7)                                  # odom origin in map (the robot's start)
    def truth(t):
        return compose_planar(origin, (0.2 * t, 0.0, 0.0))
    for k in range(51):                                        # odometry at 50 Hz with 2 % scale drift
        t = 100.0 + 0.02 * k
        est.add_odometry(t, (0.204 * (t - 100.0), 0.0, 0.0))
    t_mocap = 100.51                                           # between two odometry samples
    assert est.add_mocap(t_mocap, truth(t_mocap - 100.0))
    odom_at = est.odometry_at(t_mocap)
    assert odom_at[0] == pytest.approx(0.204 * 0.51, abs=1e-12)
    base = compose_planar(est.correction, odom_at)
    assert base == pytest.approx(truth(0.51), abs=1e-12)
    assert est.correction_time == t_mocap
    # the drift is in the correction: 0.2 * 0.51 vs 0.204 * 0.51 along the heading
    assert math.dist(est.correction[:2], origin[:2]) == pytest.approx(0.004 * 0.51, abs=1e-9)


def test_map_to_odom_refuses_unmatched_or_invalid_poses():
    est = MapToOdom(max_gap_s=0.1)
    assert not est.add_mocap(5.0, (0.0, 0.0, 0.0))             # no odometry yet
    est.add_odometry(10.0, (0.0, 0.0, 0.0))
    est.add_odometry(10.5, (0.1, 0.0, 0.0))                    # a 0.5 s hole in the odometry
    assert not est.add_mocap(10.25, (1.0, 1.0, 0.0))
    assert not est.add_mocap(11.0, (1.0, 1.0, 0.0))            # 0.5 s after the last sample
    assert not est.add_mocap(10.5, (float("nan"), 1.0, 0.0))
    assert est.correction is None and est.unmatched == 4
    assert est.add_mocap(10.55, (1.0, 1.0, 0.0))               # within max_gap_s of the last one
    assert est.correction == pytest.approx((0.9, 1.0, 0.0))


def test_map_to_odom_keeps_a_bounded_history():
    est = MapToOdom(history_s=1.0)
    for k in range(500):
        est.add_odometry(k * 0.02, (k * 0.01, 0.0, 0.0))
    est.add_odometry(0.0, (5.0, 0.0, 0.0))                     # out of order: ignored
    assert len(est._odom) <= 51
    assert est.odometry_at(5.0) is None                        # dropped
