"""Bags from BagWriter are what rosbag2 (Jazzy) writes, for every message type we record.

Every message type our nodes publish or subscribe (derived from the ``from <pkg>.msg import``
statements of ros2_ws/src, plus the recorder's and the bridge's expected topics and the
topics every node has: /rosout, lifecycle transition events) is serialized with rclpy,
written through :class:`dhc_recorder.bag_writer.BagWriter` and read back

* with rosbags (Reader + typestore CDR deserializer: no "CDR message size mismatch",
  values equal to what was serialized),
* with the mcap library and mcap_ros2's decoder (every message decodes),

and the MCAP channels' ``topic_type_hash`` must be the RIHS01 hash rosidl generated for the
installed type (``share/<pkg>/msg/<Name>.json``, as test_irobot_create_msgs_hash reads it),
the ``ros_distro`` of metadata.yaml, of the MCAP ``rosbag2`` record and of the sqlite3
schema the real distribution.
"""
import array
import ast
import dataclasses
import importlib
import json
import logging
import os
import pathlib
import sqlite3

import numpy as np
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
SRC = ROOT / "ros2_ws" / "src"
#: The distribution the bags must name ($ROS_DISTRO of a full install, else jazzy).
DISTRO = os.environ.get("ROS_DISTRO") or "jazzy"
#: Topics every rclpy node has, so ``record -a`` records their types too.
ALWAYS = {"rcl_interfaces/msg/Log", "lifecycle_msgs/msg/TransitionEvent"}


def _recorded_types():
    types = set(ALWAYS)
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.endswith(".msg") and node.level == 0:
                types |= {f"{node.module.split('.')[0]}/msg/{a.name}" for a in node.names}
    from dhc_recorder.launch_spec import ROBOT_TOPICS
    from dhc_visualization import launch_spec as viz
    for table in (ROBOT_TOPICS, viz.ROBOT_TOPICS, viz.TEAM_TOPICS, viz.FAKE_TOPICS):
        types |= {t for _, t, _ in table}
    return sorted(types)


TYPES = _recorded_types()


def _cls(msgtype):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _value(slot, depth=0):
    from rosidl_parser import definition as d
    if isinstance(slot, d.BasicType):
        t = slot.typename
        if t == "boolean":
            return True
        if t == "octet":
            return b"\x07"
        if t in ("float", "double"):
            return 1.5
        if t == "char":
            return "A"
        return 3
    if isinstance(slot, d.AbstractString):
        return "abc"                           # odd length: alignment padding follows
    if isinstance(slot, d.NamespacedType):
        msg = _cls("/".join(slot.namespaces + [slot.name]))()
        _fill(msg, depth + 1)
        return msg
    if isinstance(slot, d.Array):
        return [_value(slot.value_type, depth) for _ in range(slot.size)]
    if isinstance(slot, d.AbstractSequence):
        n = 1 if depth > 1 else 3
        if isinstance(slot, d.BoundedSequence):
            n = min(n, slot.maximum_size)
        return [_value(slot.value_type, depth) for _ in range(n)]
    raise AssertionError(f"unhandled slot type {slot!r}")


def _fill(msg, depth=0):
    for name, slot in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES):
        value = _value(slot, depth)
        try:
            setattr(msg, name, value)
        except (TypeError, AssertionError):
            # byte/char arrays: bytes / str forms
            setattr(msg, name, b"".join(value) if value and isinstance(value[0], bytes) else value)
    return msg


def _plain(x):
    """Comparable form of an rclpy or a rosbags message value."""
    if hasattr(x, "get_fields_and_field_types"):
        return {f: _plain(getattr(x, f)) for f in x.get_fields_and_field_types()}
    if hasattr(x, "__dataclass_fields__"):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)
                if f.name != "__msgtype__" and not f.name.isupper()}      # constants are UPPER_CASE
    if isinstance(x, bytes):
        return x[0] if len(x) == 1 else list(x)
    if isinstance(x, str):
        return ord(x) if len(x) == 1 and not x.isalpha() else x
    if isinstance(x, (list, tuple, array.array, np.ndarray)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _real_hash(msgtype):
    from ament_index_python.packages import get_package_share_directory
    pkg, kind, name = msgtype.split("/")
    doc = json.loads((pathlib.Path(get_package_share_directory(pkg)) / kind / f"{name}.json").read_text())
    assert doc["type_hashes"][0]["type_name"] == msgtype
    return doc["type_hashes"][0]["hash_string"]


def _samples(msgtype):
    return [_cls(msgtype)(), _fill(_cls(msgtype)())]


def test_the_recorded_types_are_derived_from_the_code():
    assert {"sensor_msgs/msg/JointState", "sensor_msgs/msg/Image", "nav_msgs/msg/Odometry",
            "dhc_interfaces/msg/StereoObservation", "visualization_msgs/msg/MarkerArray",
            "irobot_create_msgs/msg/HazardDetectionVector", "diagnostic_msgs/msg/DiagnosticArray"} <= set(TYPES)
    assert len(TYPES) >= 25


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """Every recorded type, default-constructed and filled, serialized by rclpy, in one bag."""
    from rclpy.serialization import serialize_message

    from dhc_recorder.bag_writer import BagWriter, make_qos
    from dhc_recorder.typedefs import TypeLibrary
    path = tmp_path_factory.mktemp("formats") / "bag"
    sent = {}
    with BagWriter(path, TypeLibrary(), flush_period_s=0) as w:
        for i, msgtype in enumerate(TYPES):
            topic = f"/t{i}"
            w.add_topic(topic, msgtype, [make_qos()])
            sent[topic] = (msgtype, _samples(msgtype))
            for k, msg in enumerate(sent[topic][1]):
                assert w.write(topic, serialize_message(msg), 1000 + 2 * i + k)
    return path, sent, w.topics


def test_rosbags_reads_every_type_with_the_values_written(bag):
    """Decoded with a typestore built from the bag's own embedded definitions."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    path, sent, stats = bag
    assert all(s.rejected == 0 and s.written == 2 for s in stats.values())
    assert sum(s.trimmed for s in stats.values()) > 0        # JointState & co. come 4 B too long from rclpy
    ts = get_typestore(Stores.EMPTY)
    got = {}
    with Reader(path) as r:
        assert r.ros_distro == DISTRO
        for conn in r.connections:
            ts.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            assert conn.digest == _real_hash(conn.msgtype)
        for conn, _, raw in r.messages():
            got.setdefault(conn.topic, []).append(ts.deserialize_cdr(raw, conn.msgtype))
    assert set(got) == set(sent)
    for topic, (msgtype, msgs) in sent.items():
        assert [_plain(m) for m in got[topic]] == [_plain(m) for m in msgs], msgtype


def test_mcap_library_reads_every_message_and_the_rosbag2_metadata(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, sent, _ = bag
    with open(path / "bag.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        counts = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.name == sent[channel.topic][0]
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        assert counts == {t: 2 for t in sent}
        summary = reader.get_summary()
        for channel in summary.channels.values():
            msgtype = sent[channel.topic][0]
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert channel.metadata["topic_type_hash"] == _real_hash(msgtype), msgtype
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    serialized = yaml.safe_load(record.metadata["serialized_metadata"])
    assert serialized["ros_distro"] == DISTRO
    assert serialized["message_count"] == 2 * len(sent)
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in serialized["topics_with_message_count"]}
    assert hashes == {t: _real_hash(m) for t, (m, _) in sent.items()}
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == DISTRO
    assert "rosbags" not in (path / "metadata.yaml").read_text().split("ros_distro:")[1].splitlines()[0]


def test_joint_state_from_rclpy_is_trimmed_to_its_cdr_length(tmp_path):
    """rclpy.serialize_message: 76 B for a JointState whose message ends at byte 72."""
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import JointState

    from dhc_recorder.bag_writer import BagWriter
    from dhc_recorder.cdr import cdr_end, checked_cdr
    from dhc_recorder.typedefs import TypeLibrary
    msg = JointState(name=["pan"], position=[0.5], velocity=[0.1])
    msg.header.stamp.sec, msg.header.frame_id = 5, "base"
    raw = serialize_message(msg)
    lib = TypeLibrary()
    lib.ensure("sensor_msgs/msg/JointState")
    assert len(raw) == 76 and cdr_end(lib.typestore, "sensor_msgs/msg/JointState", raw) == 72
    stored, removed = checked_cdr(lib.typestore, "sensor_msgs/msg/JointState", raw)
    assert (len(stored), removed) == (72, 4)
    assert deserialize_message(stored, JointState) == msg            # nothing a field holds was cut
    from rosbags.serde import SerdeError
    with pytest.raises(SerdeError, match="size mismatch"):          # what rosbags says of the raw bytes
        lib.typestore.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    with BagWriter(tmp_path / "bag", lib) as w:
        w.add_topic("/r1/joint_states", "sensor_msgs/msg/JointState")
        w.write("/r1/joint_states", raw, 1)
    with Reader(tmp_path / "bag") as r:
        ((conn, _, data),) = list(r.messages())
        back = lib.typestore.deserialize_cdr(data, conn.msgtype)
    assert len(data) == 72 and list(back.name) == ["pan"] and back.position.tolist() == [0.5]


def test_truncated_messages_are_rejected_logged_and_recording_goes_on(tmp_path, caplog):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from dhc_recorder.bag_writer import BagWriter
    from dhc_recorder.cdr import CdrLengthError, checked_cdr
    from dhc_recorder.typedefs import MessageTypeError, TypeLibrary
    lib = TypeLibrary()
    lib.ensure("sensor_msgs/msg/JointState")
    good = serialize_message(JointState(name=["pan", "tilt"], position=[0.5, 1.0]))
    for bad in (good[:30], b"\x00\x01", b"\x07\x07\x00\x00" + good[4:]):
        with pytest.raises(CdrLengthError):
            checked_cdr(lib.typestore, "sensor_msgs/msg/JointState", bad)
    assert issubclass(CdrLengthError, MessageTypeError)
    with caplog.at_level(logging.WARNING, logger="dhc_recorder.bag_writer"):
        with BagWriter(tmp_path / "bag", lib) as w:
            w.add_topic("/j", "sensor_msgs/msg/JointState")
            assert w.write("/j", good[:30], 1)
            assert w.write("/j", good, 2)
    assert (w.topics["/j"].rejected, w.topics["/j"].written) == (1, 1)
    assert "message rejected" in caplog.text and "/j" in caplog.text
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 1


def test_sqlite3_bags_name_the_distribution(tmp_path):
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import String

    from dhc_recorder.bag_writer import BagWriter
    from dhc_recorder.typedefs import TypeLibrary
    with BagWriter(tmp_path / "bag", TypeLibrary(), storage="sqlite3") as w:
        w.add_topic("/s", "std_msgs/msg/String")
        w.write("/s", serialize_message(String(data="x")), 1)
    db = sqlite3.connect(tmp_path / "bag" / "bag.db3")
    assert db.execute("SELECT ros_distro FROM schema").fetchall() == [(DISTRO,)]
    (text,) = db.execute("SELECT metadata FROM metadata").fetchone()
    assert yaml.safe_load(text)["ros_distro"] == DISTRO
    db.close()
    with Reader(tmp_path / "bag") as r:
        assert r.ros_distro == DISTRO
        assert [c.digest for c in r.connections] == [_real_hash("std_msgs/msg/String")]
