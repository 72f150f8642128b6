"""``foxglove_bridge``: the ROS graph on a Foxglove WebSocket (``ws://host:port``).

Needs the ``foxglove-sdk`` Python package (pip). Like ``bag_recorder`` it discovers
topics periodically (``topics`` / ``exclude`` / hidden rule), subscribes raw
(``raw=True``) with a QoS compatible with every publisher, and forwards the CDR bytes
unchanged on a Foxglove channel per topic (schema = the ros2msg definition from the
installed ``.msg`` files, message encoding ``cdr``), which the Foxglove app decodes
natively: open ``ws://<host>:<port>`` and add a 3D panel on ``/mission/markers``.

* **Latched topics.** The last message of every transient-local topic (all its
  publishers transient local, or an ``expected_topics`` entry marked ``latched``) is
  kept and sent again when a client subscribes to its channel, so a client that
  connects late still gets the ground truth, the tasks and the markers. The SDK sends a
  message to every subscriber of a channel (it has no per-client send), so clients
  already subscribed get that message once more.
* **Advertised before subscribed.** Channels of ``expected_topics`` (the team's topic
  list) are advertised and subscribed at start-up, before any client connects: a
  client never subscribes to a channel in the instant after it was advertised (which
  foxglove-sdk 0.30.3 can leave silent under load).
* **Executor.** One thread (SingleThreadedExecutor, default callback group): the
  MultiThreadedExecutor polled its own task futures (``Future.done``) at 100 % of a core.
* **Subprotocols.** The WebSocket server is foxglove-sdk's: it accepts the
  ``foxglove.sdk.v1`` and ``foxglove.sdk.v1.1`` subprotocols (Foxglove app >= 2.x,
  ``@foxglove/ws-protocol`` clients asking for them). Clients that offer only the older
  ``foxglove.websocket.v1`` are refused at the handshake by the SDK (no option to allow it).
"""
import threading

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rclpy.node import Node

from dhc_recorder.discovery import TopicSelector, message_class, subscription_qos
from dhc_recorder.typedefs import MessageTypeError, TypeLibrary, normalize_type_name
from dhc_ros_util import declare_parameters, run_node

PARAMETERS = {
    "host": ("127.0.0.1", "address the WebSocket server listens on ('0.0.0.0' = every interface)"),
    "port": (8765, "WebSocket port; 0 = any free port (logged)", {"range": (0, 65535)}),
    "topics": ([""], "fully qualified topics to forward; [''] = every topic"),
    "exclude": ([""], "regular expressions (re.search on the topic name); matching topics are skipped"),
    "discovery_period_s": (1.0, "how often the ROS graph is polled for new topics [s]", {"range": (0.01, 3600.0)}),
    "subscription_depth": (10, "history depth of each forwarding subscription [messages]", {"range": (1, 100000)}),
    "expected_topics": ([""], "'TOPIC TYPE [latched]' entries advertised and subscribed at start, before any "
                              "client or publisher; [''] = none"),
}


#: Latched topics of this type have one message per publisher (``/tf_static``: every robot's
#: stereo driver sends all its static transforms at once): their kept message is the merge.
TF_TYPE = "tf2_msgs/msg/TFMessage"


class LatchedStore:
    """Last message of each latched channel, re-sent to a client when it subscribes.

    A latched ``tf2_msgs/msg/TFMessage`` channel (``/tf_static``) keeps the union of the
    transforms it has carried (the last one per child frame), not only the last message:
    its publishers (one per robot) each send their own frames once, and a client that
    connects later must get every robot's.
    """

    def __init__(self):
        self.lock = threading.Lock()
        self.last = {}              # channel id -> (channel, data, log_time)
        self.latched = set()        # channel ids
        self.tf = {}                # channel id of a latched TFMessage channel -> {child frame: transform}
        self.resent = 0

    def mark(self, channel, msgtype=None):
        with self.lock:
            self.latched.add(channel.id())
            if msgtype is not None and normalize_type_name(msgtype) == TF_TYPE:
                self.tf[channel.id()] = {}

    def keep(self, channel, data, log_time):
        cid = channel.id()
        with self.lock:
            if cid not in self.latched:
                return
            if cid in self.tf:
                data = self._merge_tf(cid, data)
            self.last[cid] = (channel, data, log_time)

    def _merge_tf(self, cid, data):
        from rclpy.serialization import deserialize_message, serialize_message
        from tf2_msgs.msg import TFMessage
        try:
            msg = deserialize_message(bytes(data), TFMessage)
        except Exception:            # not decodable: keep it as it came
            return data
        frames = self.tf[cid]
        for t in msg.transforms:
            frames[t.child_frame_id] = t
        return serialize_message(TFMessage(transforms=[frames[k] for k in sorted(frames)]))

    def on_subscribe(self, client, channel_view):
        """foxglove ServerListener callback (SDK thread): send the kept message."""
        with self.lock:
            item = self.last.get(channel_view.id)
        if item is not None:
            channel, data, log_time = item
            channel.log(data, log_time=log_time)
            with self.lock:
                self.resent += 1


class FoxgloveBridge(Node):
    """Forwards raw ROS messages to Foxglove channels (see the module docstring)."""

    def __init__(self):
        super().__init__("foxglove_bridge")
        self.p = declare_parameters(self, PARAMETERS)
        try:
            import foxglove
        except ImportError:
            raise RuntimeError("foxglove_bridge needs the foxglove-sdk package (pip install foxglove-sdk)") from None
        self.fox = foxglove
        self.wants = TopicSelector(self.p["topics"], self.p["exclude"])
        self.types = TypeLibrary()
        self.latched = LatchedStore()
        self.channels = {}
        self.forwarded = 0
        expected = [self._parse_expected(e) for e in self.p["expected_topics"] if e.strip()]
        self.server = foxglove.start_server(name="dhc", host=self.p["host"], port=int(self.p["port"]),
                                            server_listener=self.latched)
        self.get_logger().info(f"Foxglove WebSocket server on ws://{self.p['host']}:{self.server.port}")
        for topic, msgtype, latched in expected:
            self._advertise(topic, msgtype, self._expected_qos(latched), latched)
        self._discover()
        self.create_timer(float(self.p["discovery_period_s"]), self._discover)

    @property
    def port(self):
        return self.server.port

    @staticmethod
    def _parse_expected(entry):
        parts = entry.split()
        if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "latched"):
            raise ValueError(f"expected_topics: {entry!r} is not 'TOPIC TYPE [latched]'")
        return parts[0], normalize_type_name(parts[1]), len(parts) == 3

    def _expected_qos(self, latched):
        # before any publisher exists: best effort + volatile matches every publisher; a
        # latched topic needs reliable + transient local to get the publisher's last message
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(self.p["subscription_depth"]),
                          reliability=ReliabilityPolicy.RELIABLE if latched else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def _advertise(self, topic, msgtype, qos, latched):
        """Foxglove channel + raw subscription of one topic (None: type unusable, logged)."""
        if topic in self.channels or not self.wants(topic):
            return
        try:
            cls = message_class(msgtype)
            msgdef, _ = self.types.definition(msgtype)
        except (ImportError, AttributeError, ValueError, MessageTypeError) as exc:
            self.channels[topic] = None
            self.get_logger().warning(f"not forwarding {topic} [{msgtype}]: {exc}")
            return
        channel = self.fox.Channel(topic, schema=self.fox.Schema(name=msgtype, encoding="ros2msg",
                                                                data=msgdef.encode()),
                                   message_encoding="cdr")
        self.channels[topic] = channel
        if latched:
            self.latched.mark(channel, msgtype)
        self.create_subscription(cls, topic, lambda data, info, ch=channel: self._forward(ch, data, info),
                                 qos, raw=True)
        self.get_logger().info(f"forwarding {topic} [{msgtype}]{' (latched)' if latched else ''}")

    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or not self.wants(topic):
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue
            qos = subscription_qos([p.qos_profile for p in pubs], self.p["subscription_depth"])
            self._advertise(topic, types[0], qos, qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)

    def _forward(self, channel, data, info):
        stamp = info.get("received_timestamp") if isinstance(info, dict) else None
        data = bytes(data)
        self.latched.keep(channel, data, stamp or None)
        channel.log(data, log_time=stamp or None)
        self.forwarded += 1

    def on_process_exit(self):
        """Stop the WebSocket server (dhc_ros_util.run_node calls this on shutdown)."""
        self.server.stop()


def main(args=None):
    return run_node(FoxgloveBridge, args, threads=1)
