"""foxglove_bridge as a Foxglove client sees it (real DDS, a WebSocket client speaking the
foxglove.sdk.v1 protocol): latched messages reach a client that connects late, the team's
topics are advertised before any publisher exists, and the subprotocols it accepts."""
import socket

import pytest

from foxglove_ws import FoxgloveClient, HandshakeRefused
from rosutil import spin_until

pytest.importorskip("foxglove")

LATCHED_TOPIC = "/t/truth"
PLAIN_TOPIC = "/t/pose"
NEVER_TOPIC = "/t/never_published"


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ros(ros_domain):
    import rclpy
    rclpy.init()
    node = rclpy.create_node("fox_test")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def _latched_qos():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _start_bridge(start_node, tmp_path, port):
    expected = [f"{LATCHED_TOPIC} std_msgs/msg/String latched", f"{NEVER_TOPIC} std_msgs/msg/String"]
    return start_node("dhc_visualization", "foxglove_bridge", "/",
                      {"port": port, "topics": f"['{LATCHED_TOPIC}', '{PLAIN_TOPIC}', '{NEVER_TOPIC}']",
                       "expected_topics": "[" + ", ".join(f"'{e}'" for e in expected) + "]",
                       "discovery_period_s": 0.2}, tmp_path)


def _connect(port, proc, timeout_s=30):
    import time
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return FoxgloveClient(port)
        except (ConnectionRefusedError, HandshakeRefused):
            if time.monotonic() > deadline or not proc.alive():
                raise AssertionError("bridge WebSocket did not come up:\n" + proc.log())
            time.sleep(0.1)


def _receive(client, topic, timeout_s):
    got = []

    def on(t, stamp, payload):
        if t == topic:
            got.append(payload)
            return True
        return False
    client.poll(timeout_s, on)
    return got


def test_late_client_gets_the_latched_message(ros, tmp_path, start_node):
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    port = _free_port()
    proc = _start_bridge(start_node, tmp_path, port)
    first = _connect(port, proc)
    # advertised at start-up, before any publisher: the expected topics
    assert first.wait_channels([LATCHED_TOPIC, NEVER_TOPIC], 20), (first.channels, proc.log())
    assert first.channels[LATCHED_TOPIC]["schemaName"] == "std_msgs/msg/String"
    pub = ros.create_publisher(String, LATCHED_TOPIC, _latched_qos())
    pub.publish(String(data="ground truth v1"))
    assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 30), proc.log()
    # a first client sees it live: the bridge now holds it
    first.subscribe([LATCHED_TOPIC])
    got = []
    for _ in range(600):                     # bounded: 600 x 0.05 s
        spin_until(ros, lambda: False, 0.01)
        got = _receive(first, LATCHED_TOPIC, 0.05)
        if got:
            break
    assert got and deserialize_message(got[0], String).data == "ground truth v1", proc.log()
    first.close()
    # a client that connects after the message was published gets it when it subscribes
    late = _connect(port, proc)
    assert late.wait_channels([LATCHED_TOPIC], 20)
    late.subscribe([LATCHED_TOPIC])
    got = _receive(late, LATCHED_TOPIC, 20)
    assert got, proc.log()
    assert deserialize_message(got[0], String).data == "ground truth v1"
    late.close()
    assert proc.stop() == 0, proc.log()


def test_discovered_topic_is_forwarded_and_subprotocols(ros, tmp_path, start_node):
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    port = _free_port()
    proc = _start_bridge(start_node, tmp_path, port)
    client = _connect(port, proc)
    pub = ros.create_publisher(String, PLAIN_TOPIC, 10)
    assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 30), proc.log()
    assert client.wait_channels([PLAIN_TOPIC], 20), proc.log()
    client.subscribe([PLAIN_TOPIC])
    got = []
    for k in range(400):
        pub.publish(String(data=f"pose {k}"))
        spin_until(ros, lambda: False, 0.01)
        got = _receive(client, PLAIN_TOPIC, 0.05)
        if got:
            break
    assert got and deserialize_message(got[0], String).data.startswith("pose "), proc.log()
    client.close()
    # foxglove-sdk 0.30.3 accepts foxglove.sdk.v1 and v1.1; the older foxglove.websocket.v1 is refused
    FoxgloveClient(port, "foxglove.sdk.v1.1").close()
    with pytest.raises(HandshakeRefused):
        FoxgloveClient(port, "foxglove.websocket.v1")
    assert proc.stop() == 0, proc.log()
