"""Frame check of incoming mocap poses (``mocap/pose``, geometry_msgs/PoseStamped).

Our fake world stamps its poses in ``map``; vrpn_mocap, the usual motion-capture bridge,
stamps them in ``world``. A node takes a pose whose ``header.frame_id`` is one of its
configured frames (parameter ``mocap_frame_ids``, default ``[map, world]``) as a pose in
the map frame, and drops any other pose (e.g. an ``odom`` pose, or one without a frame)
with a warning that is rate-limited, so a misconfigured publisher at 100 Hz neither
crashes the node nor floods its log.
"""
import time

#: Default of the nodes' ``mocap_frame_ids`` parameter.
DEFAULT_MOCAP_FRAME_IDS = ["map", "world"]


class PoseFrameFilter:
    """Accept poses in one of ``frame_ids``; count and warn (at most every ``warn_period_s``) on others.

    Parameters
    ----------
    logger : object with ``warning(str)``
        E.g. ``node.get_logger()``.
    frame_ids : sequence of str
        Frame ids taken as the map frame; empty strings are ignored.
    topic : str
        Name used in the warning.
    warn_period_s : float
        Shortest interval between two warnings [s].
    clock : callable, optional
        Monotonic time [s] (tests inject one).

    Raises
    ------
    ValueError
        When ``frame_ids`` names no frame.
    """

    def __init__(self, logger, frame_ids, topic="mocap/pose", warn_period_s=5.0, clock=time.monotonic):
        self.frames = tuple(str(f) for f in frame_ids if str(f))
        if not self.frames:
            raise ValueError("mocap_frame_ids: give at least one frame id (e.g. [map, world])")
        self.logger, self.topic, self.period, self.clock = logger, topic, float(warn_period_s), clock
        self.rejected = 0            # poses dropped since start
        self._since_warning = 0
        self._last_warning = None

    def accept(self, msg):
        """True if ``msg.header.frame_id`` is an accepted frame; else count, maybe warn, False."""
        frame = msg.header.frame_id
        if frame in self.frames:
            return True
        self.rejected += 1
        self._since_warning += 1
        now = self.clock()
        if self._last_warning is None or now - self._last_warning >= self.period:
            self.logger.warning(
                f"{self.topic}: dropped {self._since_warning} pose(s) in frame {frame!r} (accepted frames: "
                f"{', '.join(self.frames)}; set mocap_frame_ids to take another frame as the map frame)")
            self._last_warning, self._since_warning = now, 0
        return False
