"""TF for the dhc nodes without tf2_ros (not installable from the pip wheels).

The nodes publish ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static`` themselves, with the
QoS that tf2_ros' ``TransformBroadcaster`` and ``StaticTransformBroadcaster`` use, so
every TF consumer (RViz, Foxglove, tf2_ros buffers, ``tf2_echo``) sees them:

* ``/tf``: reliable, volatile, keep last 100;
* ``/tf_static``: reliable, transient local, keep last 1 (each publisher sends *all* its
  static transforms in one message, so a late joiner gets them all); subscribers keep
  last 100 (``TF_STATIC_LISTENER_QOS``), one message per publisher.

Frames of one robot (README.md "Frames"), ``<p>`` being its ``frame_prefix`` (``r1/``):
``map`` -> ``<p>odom`` (motion capture, base driver) -> ``<p>base_link`` (odometry, base
driver) -> ``<p>pan_link`` (pan angle, stereo driver) -> ``<p>stereo_left_optical_frame``
and ``<p>stereo_right_optical_frame`` (static, stereo driver).
"""
import bisect
import math
import threading

import numpy as np
from geometry_msgs.msg import TransformStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: QoS of ``/tf`` (tf2_ros ``DynamicBroadcasterQoS``).
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: QoS of ``/tf_static`` (tf2_ros ``StaticBroadcasterQoS``).
TF_STATIC_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: QoS to *subscribe* to ``/tf_static`` (tf2_ros ``StaticListenerQoS``): keep last 100, so
#: the latched messages of several publishers (one per robot) that arrive together all stay
#: in the reader's history; with depth 1 all but the last of them are dropped.
TF_STATIC_LISTENER_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"


class FrameError(ValueError):
    """A frame id or a transform is invalid."""


def frame_id(prefix, name):
    """``prefix + name``: the robot's frame ``name`` (``"r1/" + "odom"``).

    Raises
    ------
    FrameError
        If the result is empty or has a leading ``/`` (tf2 rejects those).
    """
    out = f"{prefix}{name}"
    if not name or out.startswith("/"):
        raise FrameError(f"frame id {out!r}: must be non-empty without a leading '/' "
                         f"(frame_prefix {prefix!r}, name {name!r})")
    return out


def quaternion_from_matrix(rotation):
    """Unit quaternion ``(x, y, z, w)`` (w >= 0) of a rotation matrix, shape ``(3, 3)``."""
    m = np.asarray(rotation, dtype=float)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise FrameError(f"rotation: expected a finite 3x3 matrix, got shape {m.shape}")
    if np.abs(m.T @ m - np.eye(3)).max() > 1e-6 or np.linalg.det(m) < 0:
        raise FrameError("rotation: not a proper rotation matrix")
    # Shepperd's method: the largest of the four squared components first
    tr = np.trace(m)
    cand = np.array([1.0 + 2.0 * m[0, 0] - tr, 1.0 + 2.0 * m[1, 1] - tr, 1.0 + 2.0 * m[2, 2] - tr, 1.0 + tr])
    k = int(np.argmax(cand))
    s = 2.0 * math.sqrt(max(cand[k], 0.0))
    if k == 3:
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4.0]
    elif k == 0:
        q = [s / 4.0, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif k == 1:
        q = [(m[0, 1] + m[1, 0]) / s, s / 4.0, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4.0, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q) / np.linalg.norm(q)
    return tuple(float(v) for v in (-q if q[3] < 0 else q))


def matrix_from_quaternion(x, y, z, w):
    """Rotation matrix, shape ``(3, 3)``, of a quaternion (normalized first)."""
    q = np.array([x, y, z, w], dtype=float)
    n = np.linalg.norm(q)
    if not (np.isfinite(q).all() and n > 0):
        raise FrameError(f"quaternion {tuple(q)}: must be finite and non-zero")
    x, y, z, w = q / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def yaw_of(q):
    """Yaw (rad) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def transform_stamped(parent, child, stamp, rotation=None, translation=(0.0, 0.0, 0.0), yaw=None):
    """A geometry_msgs/TransformStamped ``parent`` -> ``child``: ``p_parent = R p_child + t``.

    Parameters
    ----------
    parent, child : str
        Frame ids.
    stamp : builtin_interfaces/Time
    rotation : array_like, shape ``(3, 3)``, optional
        ``R``, the child's axes in the parent (identity when neither it nor ``yaw`` is given).
    translation : array_like, shape ``(3,)``
        ``t``, the child's origin in the parent, m.
    yaw : float, optional
        A rotation about z by this angle, rad, instead of ``rotation``.
    """
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id, t.child_frame_id = parent, child
    tr = np.asarray(translation, dtype=float)
    if tr.shape != (3,) or not np.isfinite(tr).all():
        raise FrameError(f"{parent} -> {child}: translation must be 3 finite numbers")
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in tr)
    if yaw is not None:
        q = (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    elif rotation is not None:
        q = quaternion_from_matrix(rotation)
    else:
        q = (0.0, 0.0, 0.0, 1.0)
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = q
    return t


def compose_planar(a, b):
    """Planar pose ``a ∘ b`` of ``(x, y, yaw)`` tuples (``b`` expressed in ``a``'s frame)."""
    x, y, th = a
    c, s = math.cos(th), math.sin(th)
    return (x + c * b[0] - s * b[1], y + s * b[0] + c * b[1], math.atan2(math.sin(th + b[2]), math.cos(th + b[2])))


def invert_planar(a):
    """Inverse of the planar pose ``(x, y, yaw)``."""
    x, y, th = a
    c, s = math.cos(th), math.sin(th)
    return (-(c * x + s * y), s * x - c * y, -th)


class MapToOdom:
    """``map`` -> ``odom`` from motion capture (``map`` -> ``base_link``) and odometry.

    ``T_map_odom = T_map_base(t) * T_odom_base(t)^-1`` with the odometry interpolated at the
    stamp ``t`` of each motion-capture pose, so ``map -> odom -> base_link`` reproduces the
    motion-capture pose and ``map -> odom`` absorbs the odometry's drift (REP 105). Planar:
    motion capture's height, roll and pitch are not used (base_link is on the floor).

    Parameters
    ----------
    history_s : float
        Odometry kept for matching, s.
    max_gap_s : float
        A motion-capture stamp farther than this from every odometry sample is not used, s.
    """

    def __init__(self, history_s=2.0, max_gap_s=0.1):
        self.history_s, self.max_gap_s = float(history_s), float(max_gap_s)
        self._odom = []                  # [(t s, (x, y, yaw))], increasing t
        self._lock = threading.Lock()
        self.correction = None           # (x, y, yaw) of map -> odom
        self.correction_time = None      # stamp of the mocap pose it came from, s
        self.unmatched = 0               # mocap poses without odometry around their stamp

    def add_odometry(self, t, pose):
        """Odometry pose ``(x m, y m, yaw rad)`` of base_link in odom at stamp ``t`` (s)."""
        with self._lock:
            if self._odom and t <= self._odom[-1][0]:
                return
            self._odom.append((float(t), tuple(float(v) for v in pose)))
            cut = bisect.bisect_left([s for s, _ in self._odom], t - self.history_s)
            del self._odom[:cut]

    def odometry_at(self, t):
        """Odometry interpolated at ``t`` (s), or None when no sample is within ``max_gap_s``."""
        with self._lock:
            hist = list(self._odom)
        if not hist:
            return None
        stamps = [s for s, _ in hist]
        k = bisect.bisect_left(stamps, t)
        if k == 0 or k == len(hist):
            s, pose = hist[0] if k == 0 else hist[-1]
            return pose if abs(s - t) <= self.max_gap_s else None
        (t0, a), (t1, b) = hist[k - 1], hist[k]
        if t1 - t0 > 2.0 * self.max_gap_s:
            return None
        w = (t - t0) / (t1 - t0)
        dth = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * dth)

    def add_mocap(self, t, pose):
        """Motion-capture pose ``(x, y, yaw)`` of base_link in map at stamp ``t`` (s).

        Returns
        -------
        bool
            Whether the correction was updated.
        """
        if not all(math.isfinite(v) for v in (t, *pose)):
            self.unmatched += 1
            return False
        odom = self.odometry_at(t)
        if odom is None:
            self.unmatched += 1
            return False
        self.correction = compose_planar(tuple(pose), invert_planar(odom))
        self.correction_time = float(t)
        return True


def stamp_seconds(stamp):
    """builtin_interfaces/Time as float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


class BaseFrames:
    """The base driver's part of the tree: ``odom -> base_link`` and ``map -> odom``.

    :meth:`publish` sends one TFMessage on ``/tf`` per odometry sample: ``odom_frame ->
    base_frame`` from the odometry, and, once motion capture has been heard (subscribed on
    ``mocap_topic`` with a best-effort QoS, so best-effort and reliable publishers both
    connect), ``map_frame -> odom_frame`` (:class:`MapToOdom`) stamped like the odometry.
    ``map -> odom`` is left out while the last usable motion-capture pose is older than
    ``mocap_timeout_s``: TF consumers then see the map frame go stale instead of a frozen
    correction.

    Parameters
    ----------
    node : rclpy.node.Node
    map_frame, odom_frame, base_frame : str
        Frame ids (prefixed already).
    mocap_topic : str
        geometry_msgs/PoseStamped of base_link in the map frame.
    mocap_timeout_s : float
        Age of the last motion-capture pose beyond which ``map -> odom`` is not sent, s.
    """

    def __init__(self, node, map_frame, odom_frame, base_frame, mocap_topic="mocap/pose", mocap_timeout_s=1.0):
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import qos_profile_sensor_data
        from tf2_msgs.msg import TFMessage
        self._tf_type = TFMessage
        self.map_frame, self.odom_frame, self.base_frame = map_frame, odom_frame, base_frame
        self.mocap_timeout_s = float(mocap_timeout_s)
        self.map_to_odom = MapToOdom()
        self.pub = node.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        node.create_subscription(PoseStamped, mocap_topic, self._on_mocap, qos_profile_sensor_data)

    def _on_mocap(self, msg):
        p = msg.pose.position
        self.map_to_odom.add_mocap(stamp_seconds(msg.header.stamp), (p.x, p.y, yaw_of(msg.pose.orientation)))

    def publish(self, stamp, x, y, yaw):
        """Send the transforms for the odometry pose ``(x m, y m, yaw rad)`` at ``stamp``."""
        t = stamp_seconds(stamp)
        self.map_to_odom.add_odometry(t, (x, y, yaw))
        tfs = [transform_stamped(self.odom_frame, self.base_frame, stamp, translation=(x, y, 0.0), yaw=yaw)]
        corr, corr_t = self.map_to_odom.correction, self.map_to_odom.correction_time
        if corr is not None and t - corr_t <= self.mocap_timeout_s:
            tfs.append(transform_stamped(self.map_frame, self.odom_frame, stamp,
                                         translation=(corr[0], corr[1], 0.0), yaw=corr[2]))
        self.pub.publish(self._tf_type(transforms=tfs))
