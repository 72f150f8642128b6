"""``bag_recorder``: record every topic of a run into a rosbag2 MCAP bag.

What ``ros2 bag record -a -s mcap`` does on a full ROS install (rosbag2 is not
installable from pip): every ``discovery_period_s`` the ROS graph is polled
(``get_topic_names_and_types``); each new topic that is selected (``topics``, or all)
and not excluded (``exclude`` regular expressions, hidden topics) gets a raw
subscription (``raw=True``: the serialized CDR bytes are written unchanged) with a QoS
compatible with every current publisher (reliable only if all publishers are, transient
local only if all are, so latched topics such as ``auction/task`` and
``/fake_world/landmarks`` are recorded even when published before the recorder
started). The bag (:class:`dhc_recorder.bag_writer.BagWriter`) embeds each topic's
message definition, RIHS01 type hash (as the publishers report it) and the publishers'
``offered_qos_profiles``; custom types (dhc_interfaces) are read from their installed
``share/<pkg>/msg`` files. On SIGINT/SIGTERM the queue is written out and the bag
closed, so ``metadata.yaml`` is complete.

Discovery is periodic, so a node's first messages can be published before the recorder
has subscribed (a triangulation node's first observation right after its start, say).
``expected_topics`` closes that gap for topics known in advance: they are subscribed at
start (reliable; transient local when marked ``latched``), and their bag connection is
made at their first message, with the publishers' QoS and type hash of that moment.

Images (``sensor_msgs/Image`` and ``CompressedImage``) can be decimated or left out:
``image_every`` N keeps every Nth image *stamp* of each camera group (the topics that
share a parent below the camera, ``/r1/stereo`` for ``/r1/stereo/left/image_raw``), so
the left and right image of a pair are kept or dropped together and a replay still finds
complete pairs; 0 records no image at all.
"""
import collections
import pathlib
import threading
import time

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from dhc_recorder.bag_writer import BagWriter
from dhc_recorder.discovery import TopicSelector, message_class, offered_qos, subscription_qos
from dhc_recorder.typedefs import MessageTypeError, TypeLibrary, normalize_type_name
from dhc_ros_util import declare_parameters, run_node
from dhc_ros_util.drain import take_pending

PARAMETERS = {
    "output_dir": ("", "bag directory to create (must not exist); '' = ./bag_<YYYYmmdd-HHMMSS>"),
    "topics": ([""], "fully qualified topics to record; [''] = every topic"),
    "exclude": ([""], "regular expressions (re.search on the topic name); matching topics are skipped"),
    "include_hidden": (False, "also record hidden topics (a name token starting with '_')"),
    "storage": ("mcap", "rosbag2 storage plugin: mcap (or sqlite3)"),
    "max_queue": (5000, "messages waiting to be written before new ones are dropped [messages]",
                  {"range": (1, 10000000)}),
    "subscription_depth": (100, "history depth of each recording subscription [messages]", {"range": (1, 100000)}),
    "drain_backlog": (True, "each callback also takes the messages already waiting in its subscription (up to "
                            "subscription_depth); false: one per executor cycle, as rclpy does (a slow cycle "
                            "then caps every topic's rate)"),
    "discovery_period_s": (0.5, "how often the ROS graph is polled for new topics [s]", {"range": (0.01, 3600.0)}),
    "flush_period_s": (1.0, "write buffered messages to disk at least this often [s]; 0 = only at close",
                       {"range": (0.0, 3600.0)}),
    "expected_topics": ([""], "'TOPIC TYPE [latched]' entries subscribed at start, before any publisher "
                              "exists, so their first messages are not lost to discovery delays"),
    "close_timeout_s": (25.0, "longest the shutdown may take to write the queued messages and the bag's "
                              "metadata before the process dumps its stacks and exits 1 [s] (rosbags' YAML "
                              "dump took over 15 s at load 35; dhc-mission waits up to 30 s after SIGINT)",
                        {"range": (1.0, 600.0)}),
    "image_every": (1, "record every Nth image stamp of each camera (both images of a pair together); "
                       "1 = every image, 0 = no images [pairs]", {"range": (0, 1000000)}),
}
#: Message types ``image_every`` applies to.
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
#: Decisions remembered per camera group (the stamps of the latest pairs).
_DECISIONS_KEPT = 64


def image_group(topic):
    """The camera group of an image topic: its name without the last two tokens
    (``/r1/stereo`` for ``/r1/stereo/left/image_raw``), or its parent for short names."""
    parts = topic.rstrip("/").split("/")
    return "/".join(parts[:-2]) if len(parts) > 3 else "/".join(parts[:-1])


def cdr_header_stamp(data):
    """(sec, nanosec) of the ``std_msgs/Header`` that starts a CDR message (4-byte
    encapsulation header, then int32 sec and uint32 nanosec, little or big endian),
    or None when the bytes are too short."""
    if len(data) < 12:
        return None
    order = "little" if data[1] & 1 else "big"
    return (int.from_bytes(data[4:8], order, signed=True), int.from_bytes(data[8:12], order))


class ImageDecimator:
    """Keeps every ``every``-th image stamp of each camera group (see module docstring).

    Parameters
    ----------
    every : int
        >= 0; 1 keeps every image, 0 none.
    """

    def __init__(self, every):
        if isinstance(every, bool) or not isinstance(every, int) or every < 0:
            raise ValueError(f"image_every must be an integer >= 0, got {every!r}")
        self.every = every
        self._count = collections.Counter()               # group -> stamps seen
        self._decided = {}                                # group -> OrderedDict stamp -> keep
        self._lock = threading.Lock()

    def keep(self, topic, data):
        """Whether to record this image message (raw CDR ``data``) of ``topic``."""
        if self.every == 1:
            return True
        if self.every == 0:
            return False
        stamp = cdr_header_stamp(data)
        if stamp is None:
            return True                                   # not ours to judge: the bag gets it
        group = image_group(topic)
        with self._lock:
            decided = self._decided.setdefault(group, collections.OrderedDict())
            if stamp not in decided:
                decided[stamp] = self._count[group] % self.every == 0
                self._count[group] += 1
                while len(decided) > _DECISIONS_KEPT:
                    decided.popitem(last=False)
            return decided[stamp]


class BagRecorder(Node):
    """Discovers topics and writes their raw messages to a :class:`BagWriter`."""

    def __init__(self):
        super().__init__("bag_recorder")
        self.p = declare_parameters(self, PARAMETERS)
        self.teardown_bound_s = float(self.p["close_timeout_s"])     # read by dhc_ros_util.run_node
        out = self.p["output_dir"] or f"bag_{time.strftime('%Y%m%d-%H%M%S')}"
        self.wants = TopicSelector(self.p["topics"], self.p["exclude"], self.p["include_hidden"])
        self.writer = BagWriter(pathlib.Path(out).resolve(), TypeLibrary(), storage=self.p["storage"],
                                max_queue=int(self.p["max_queue"]),
                                flush_period_s=float(self.p["flush_period_s"])).open()
        self.images = ImageDecimator(int(self.p["image_every"]))
        self.image_topics = set()
        self.subs = {}
        self.expected = {}              # expected topic -> type (connection made at the first message)
        self.skipped = {}               # topic -> reason (logged once)
        self.cb_group = ReentrantCallbackGroup()
        self.get_logger().info(f"recording into {self.writer.path} ({self.p['storage']})"
                               f"{'' if not self.wants.include else ', topics ' + str(sorted(self.wants.include))}")
        self._declare_lock = threading.Lock()
        for entry in self.p["expected_topics"]:
            if entry.strip():
                self._expect(entry)
        self._discover()
        self.create_timer(float(self.p["discovery_period_s"]), self._discover)

    def _expect(self, entry):
        """Subscribe to an expected topic now; its bag connection is made at its first message."""
        parts = entry.split()
        if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "latched"):
            raise ValueError(f"expected_topics: {entry!r} is not 'TOPIC TYPE [latched]'")
        topic, msgtype = parts[0], normalize_type_name(parts[1])
        if not self.wants(topic) or not self._wants_type(topic, msgtype):
            return
        try:
            cls = message_class(msgtype)
            self.writer.types.ensure(msgtype)
        except (ImportError, AttributeError, ValueError, MessageTypeError) as exc:
            self._skip(topic, f"expected type {msgtype} unusable ({exc})")
            return
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(self.p["subscription_depth"]),
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if len(parts) == 3 else DurabilityPolicy.VOLATILE)
        self.expected[topic] = msgtype
        self.subs[topic] = self.create_subscription(
            cls, topic, lambda data, info, t=topic: self._on_message(t, data, info), qos,
            raw=True, callback_group=self.cb_group)
        self.get_logger().info(f"recording {topic} [{msgtype}] (expected)")

    def _declare_expected(self, topic):
        """Bag connection of an expected topic, with its publishers' QoS and type hash."""
        with self._declare_lock:
            if topic in self.writer.topics:
                return
            msgtype = self.expected[topic]
            pubs = [p for p in self.get_publishers_info_by_topic(topic) if p.topic_type == msgtype]
            type_hash = str(pubs[0].topic_type_hash) if pubs else ""
            self.writer.add_topic(topic, msgtype, [offered_qos(p) for p in pubs],
                                  type_hash if type_hash.startswith("RIHS01_") else None)

    def _wants_type(self, topic, msgtype):
        """False for image topics when ``image_every`` is 0 (logged once); notes image topics."""
        if msgtype not in IMAGE_TYPES:
            return True
        if self.images.every == 0:
            if topic not in self.skipped:
                self.skipped[topic] = "image_every: 0"
                self.get_logger().info(f"not recording {topic}: images off (image_every: 0)")
            return False
        self.image_topics.add(topic)
        return True

    def _skip(self, topic, reason):
        if self.skipped.get(topic) != reason:
            self.skipped[topic] = reason
            self.get_logger().warning(f"not recording {topic}: {reason}")

    def _discover(self):
        if not self.writer.is_open:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or not self.wants(topic):
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue                  # no publisher yet: its QoS is unknown
            msgtype = types[0]
            if not self._wants_type(topic, msgtype):
                continue
            if len(types) > 1:
                self._skip(topic, f"several types {types}; recording only {msgtype}")
            pubs = [p for p in pubs if p.topic_type == msgtype] or pubs
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                self._skip(topic, f"message type {msgtype} not importable ({exc})")
                continue
            type_hash = str(pubs[0].topic_type_hash)
            try:
                self.writer.add_topic(topic, msgtype, [offered_qos(p) for p in pubs],
                                      type_hash if type_hash.startswith("RIHS01_") else None)
            except MessageTypeError as exc:
                self._skip(topic, str(exc))
                continue
            qos = subscription_qos([p.qos_profile for p in pubs], self.p["subscription_depth"])
            self.subs[topic] = self.create_subscription(
                cls, topic, lambda data, info, t=topic: self._on_message(t, data, info), qos,
                raw=True, callback_group=self.cb_group)
            self.skipped.pop(topic, None)
            self.get_logger().info(f"recording {topic} [{msgtype}]")

    def _on_message(self, topic, data, info):
        self._record(topic, data, info)
        sub = self.subs.get(topic) if self.p["drain_backlog"] else None
        if sub is not None:                # the backlog too: the executor takes one per cycle
            for more, more_info in take_pending(sub, self.p["subscription_depth"]):
                self._record(topic, more, more_info)

    def _record(self, topic, data, info):
        if topic in self.image_topics and not self.images.keep(topic, data):
            return
        if topic not in self.writer.topics and topic in self.expected:
            self._declare_expected(topic)
        stamp = None
        if isinstance(info, dict):
            stamp = info.get("received_timestamp") or None
        if not self.writer.write(topic, data, stamp):
            self.get_logger().warning(f"{topic}: message dropped (queue of {self.p['max_queue']} full)",
                                      throttle_duration_sec=2.0)

    def on_process_exit(self):
        """Close the bag (called by dhc_ros_util.run_node on SIGINT/SIGTERM)."""
        stats = self.writer.close()
        total = sum(s.written for s in stats.values())
        dropped = sum(s.dropped for s in stats.values())
        self.get_logger().info(f"bag closed: {self.writer.path}, {total} messages on {len(stats)} topics, "
                               f"{dropped} dropped")


def main(args=None):
    return run_node(BagRecorder, args, threads=1)
