"""foxglove_bridge's latched store: a late client gets every robot's /tf_static frames."""
import pytest


class FakeChannel:
    def __init__(self, cid):
        self.cid, self.sent = cid, []

    def id(self):
        return self.cid

    def log(self, data, log_time=None):
        self.sent.append(data)


class View:
    def __init__(self, cid):
        self.id = cid


def _tf(parent, child, x):
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import serialize_message
    from tf2_msgs.msg import TFMessage
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = parent, child
    t.transform.translation.x = x
    t.transform.rotation.w = 1.0
    return serialize_message(TFMessage(transforms=[t]))


def test_latched_tf_static_keeps_the_union_of_every_publishers_frames():
    pytest.importorskip("foxglove")
    from rclpy.serialization import deserialize_message
    from tf2_msgs.msg import TFMessage

    from dhc_visualization.foxglove_bridge_node import LatchedStore
    store, tf_static, markers = LatchedStore(), FakeChannel(1), FakeChannel(2)
    store.mark(tf_static, "tf2_msgs/msg/TFMessage")
    store.mark(markers, "visualization_msgs/msg/MarkerArray")
    store.keep(tf_static, _tf("r1/pan_link", "r1/stereo_left_optical_frame", 0.1), 10)
    store.keep(tf_static, _tf("r2/pan_link", "r2/stereo_left_optical_frame", 0.2), 11)
    store.keep(tf_static, _tf("r1/pan_link", "r1/stereo_left_optical_frame", 0.3), 12)   # r1 again: replaced
    store.keep(markers, b"first", 1)
    store.keep(markers, b"second", 2)
    store.on_subscribe(None, View(1))
    store.on_subscribe(None, View(2))
    merged = deserialize_message(tf_static.sent[-1], TFMessage)
    got = {(t.header.frame_id, t.child_frame_id): t.transform.translation.x for t in merged.transforms}
    assert got == {("r1/pan_link", "r1/stereo_left_optical_frame"): 0.3,
                   ("r2/pan_link", "r2/stereo_left_optical_frame"): 0.2}
    assert markers.sent == [b"second"]                  # other latched topics: the last message
    assert store.resent == 2
