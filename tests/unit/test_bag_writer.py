"""dhc_recorder.bag_writer.BagWriter: rosbag2 MCAP bags of serialized messages, without ROS."""
import os
import shutil
import threading
import time

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.interfaces import QosDurability, QosHistory, QosReliability, QosTime
from rosbags.rosbag2 import Reader

from dhc_hardware.errors import HardwareConfigError
from dhc_recorder.bag_writer import INFINITE_QOS_TIME, BagWriter, make_qos, qos_time
from dhc_recorder.typedefs import MessageTypeError, TypeLibrary
from dhc_replay.bag_reader import BagReader

STRING = "std_msgs/msg/String"


@pytest.fixture(scope="module")
def lib():
    return TypeLibrary()


def _string(lib, text):
    return lib.typestore.serialize_cdr(lib.typestore.types[STRING](data=text), STRING)


def test_round_trip_metadata_qos_and_values(tmp_path, lib):
    lib.ensure(STRING)
    qos = make_qos("keep_last", 7, "best_effort", "transient_local", deadline_ns=1_500_000_000)
    with BagWriter(tmp_path / "bag", lib) as w:
        w.add_topic("/a", "std_msgs/String", [qos])                 # pkg/Name form accepted
        w.add_topic("/b", "dhc_interfaces/msg/TaskStatus")
        for i in range(5):
            assert w.write("/a", _string(lib, f"m{i}"), 1000 + i)
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == (os.environ.get("ROS_DISTRO") or "jazzy")
    assert meta["storage_identifier"] == "mcap" and meta["message_count"] == 5
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 1000 and meta["duration"]["nanoseconds"] == 4
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/a"]["message_count"] == 5 and topics["/b"]["message_count"] == 0
    (q,) = topics["/a"]["topic_metadata"]["offered_qos_profiles"]
    assert q["depth"] == 7 and q["reliability"] == "best_effort" and q["durability"] == "transient_local"
    assert q["deadline"] == {"sec": 1, "nsec": 500_000_000}
    assert q["lifespan"] == {"sec": 2147483647, "nsec": 4294967295}
    with Reader(tmp_path / "bag") as r:
        conn = {c.topic: c for c in r.connections}
        assert conn["/a"].ext.offered_qos_profiles[0].reliability == QosReliability.BEST_EFFORT
        assert conn["/a"].digest == lib.definition(STRING)[1]
        values = [lib.typestore.deserialize_cdr(raw, c.msgtype).data for c, t, raw in r.messages()]
    assert values == [f"m{i}" for i in range(5)]


def test_publisher_hash_is_kept_when_it_differs(tmp_path, lib, caplog):
    fake = "RIHS01_" + "ab" * 32
    with BagWriter(tmp_path / "bag", lib) as w:
        stats = w.add_topic("/a", STRING, type_hash=fake)
        assert stats.type_hash == fake
    assert "differs" in caplog.text
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["topics_with_message_count"][0]["topic_metadata"]["type_description_hash"] == fake


def test_topic_errors_and_unknown_topics(tmp_path, lib):
    with BagWriter(tmp_path / "bag", lib) as w:
        w.add_topic("/a", STRING)
        assert w.add_topic("/a", STRING).msgtype == STRING            # idempotent
        with pytest.raises(MessageTypeError, match="already recorded"):
            w.add_topic("/a", "std_msgs/msg/Int32")
        with pytest.raises(MessageTypeError, match="no interface file"):
            w.add_topic("/c", "nope_msgs/msg/Nope")
        with pytest.raises(MessageTypeError, match="expected 'package/msg/Name'"):
            w.add_topic("/d", "garbage")
        assert w.write("/undeclared", b"\x00\x01\x00\x00") is False
        assert w.dropped_unknown == 1
    assert w.write("/a", _string(lib, "late")) is False                # closed
    assert w.topics["/a"].dropped == 1
    assert w.close() == w.topics                                        # idempotent
    with pytest.raises(MessageTypeError, match="not open"):
        w.add_topic("/e", STRING)


def test_bad_configuration(tmp_path, lib):
    with pytest.raises(HardwareConfigError, match="storage"):
        BagWriter(tmp_path / "a", lib, storage="rosbag1")
    with pytest.raises(HardwareConfigError, match="max_queue"):
        BagWriter(tmp_path / "a", lib, max_queue=0)
    with pytest.raises(HardwareConfigError, match="flush_period_s"):
        BagWriter(tmp_path / "a", lib, flush_period_s=float("nan"))
    (tmp_path / "exists").mkdir()
    with pytest.raises(HardwareConfigError, match="exists already"):
        BagWriter(tmp_path / "exists", lib)


def test_full_queue_drops_and_counts_without_blocking(tmp_path, lib):
    w = BagWriter(tmp_path / "bag", lib, max_queue=4, flush_period_s=0).open()
    w.add_topic("/a", STRING)
    gate = threading.Event()
    real = w._handle

    def slow(item):
        gate.wait(10)
        real(item)

    w._handle = slow
    t0 = time.monotonic()
    results = [w.write("/a", _string(lib, str(i)), i + 1) for i in range(20)]
    assert time.monotonic() - t0 < 1.0                  # producers never block
    gate.set()
    stats = w.close()["/a"]
    assert results.count(False) == stats.dropped >= 15
    assert stats.written == results.count(True) and stats.written + stats.dropped == 20
    assert sum(1 for _ in BagReader(tmp_path / "bag").messages()) == stats.written


def test_periodic_flush_makes_an_open_bag_readable(tmp_path, lib):
    w = BagWriter(tmp_path / "bag", lib, flush_period_s=0.05).open()
    w.add_topic("/a", STRING)
    for i in range(50):
        w.write("/a", _string(lib, f"x{i}"), i + 1)
    time.sleep(0.4)
    copy = tmp_path / "copy.mcap"
    shutil.copy(tmp_path / "bag" / "bag.mcap", copy)     # what a SIGKILL would leave
    reader = BagReader(copy)
    got = [reader.decode(m).data for m in reader.messages()]
    assert got == [f"x{i}" for i in range(50)]
    assert [d.kind for d in reader.damage] == ["no_footer"]
    w.close()
    reader = BagReader(tmp_path / "bag")
    assert sum(1 for _ in reader.messages()) == 50 and reader.damage == []


def test_explicit_flush_starts_a_new_chunk(tmp_path, lib):
    with BagWriter(tmp_path / "bag", lib, flush_period_s=0) as w:
        w.add_topic("/a", STRING)
        for i in range(6):
            w.write("/a", _string(lib, str(i)), i + 1)
            if i % 2:
                w.flush()
    offsets = [m.offset for m in BagReader(tmp_path / "bag").messages()]
    assert len(set(offsets)) == 3


def test_sqlite3_storage(tmp_path, lib):
    with BagWriter(tmp_path / "bag", lib, storage="sqlite3") as w:
        w.add_topic("/a", STRING)
        w.write("/a", _string(lib, "db"), 5)
    with Reader(tmp_path / "bag") as r:
        assert [lib.typestore.deserialize_cdr(raw, c.msgtype).data for c, _, raw in r.messages()] == ["db"]


def test_qos_helpers():
    assert qos_time(None) == qos_time(-1) == qos_time(2**63 - 1) == INFINITE_QOS_TIME
    assert qos_time(2_000_000_001) == QosTime(2, 1)
    q = make_qos(history=3, durability="nonsense", reliability=99)
    assert q.history == QosHistory.UNKNOWN and q.durability == QosDurability.UNKNOWN
    assert q.reliability == QosReliability.UNKNOWN


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(payloads=st.lists(st.tuples(st.text(max_size=40), st.binary(max_size=12)), min_size=1, max_size=30),
       t0=st.integers(1, 2**62))
def test_valid_messages_are_stored_byte_for_byte_up_to_their_end(tmp_path_factory, lib, payloads, t0):
    """Bytes after a message's end are trimmed to its 4-byte CDR alignment; the rest is kept."""
    path = tmp_path_factory.mktemp("prop") / "bag"
    sent = []
    payloads = [(text, tail, t0 + i) for i, (text, tail) in enumerate(payloads)]
    with BagWriter(path, lib, flush_period_s=0) as w:
        w.add_topic("/raw", STRING)
        for text, tail, stamp in payloads:
            data = bytes(_string(lib, text))
            sent.append((data, len(data) + len(tail) > (len(data) + 3) & ~3))
            assert w.write("/raw", data + tail, stamp)
    stats = w.topics["/raw"]
    assert stats.written == len(payloads) and stats.rejected == 0
    assert stats.trimmed == sum(trim for _, trim in sent)
    got = [(m.data, m.log_time_ns) for m in BagReader(path).messages()]
    assert [d for d, _ in got] == [d + tail[:((len(d) + 3) & ~3) - len(d)]
                                   for (d, _), (_, tail, _) in zip(sent, payloads)]
    assert [s for _, s in got] == [s for _, _, s in payloads]
    with Reader(path) as r:
        assert [lib.typestore.deserialize_cdr(raw, c.msgtype).data for c, _, raw in r.messages()] == \
            [t for t, _, _ in payloads]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(payloads=st.lists(st.binary(max_size=64), min_size=1, max_size=20))
def test_garbage_is_rejected_or_readable_and_recording_goes_on(tmp_path_factory, lib, payloads):
    path = tmp_path_factory.mktemp("garbage") / "bag"
    with BagWriter(path, lib, flush_period_s=0) as w:
        w.add_topic("/raw", STRING)
        for i, data in enumerate(payloads):
            assert w.write("/raw", data, i + 1)
        assert w.write("/raw", _string(lib, "after"), len(payloads) + 1)      # recording goes on
    stats = w.topics["/raw"]
    assert stats.written + stats.rejected == len(payloads) + 1
    with Reader(path) as r:                 # rosbags reads whatever was stored, no size mismatch
        values = [lib.typestore.deserialize_cdr(raw, c.msgtype).data for c, _, raw in r.messages()]
    assert len(values) == stats.written and values[-1] == "after"
