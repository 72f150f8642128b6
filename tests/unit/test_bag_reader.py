"""dhc_replay.bag_reader: sequential, damage-tolerant MCAP reading (truncation, garbage, bad CDR)."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dhc_replay.bag_reader import BagFormatError, BagReader, Damage

T0_NS = 1_797_000_000_000_000_000


def synthetic_bag(path, n_obs=300, image_side=200, n_images=60):
    """A bag of rosbags-serialized observations, estimates and images, several MCAP chunks."""
    from dhc_recorder.bag_writer import BagWriter
    from dhc_recorder.typedefs import TypeLibrary
    lib = TypeLibrary()
    ts = lib.typestore
    w = BagWriter(path, lib, flush_period_s=0).open()
    for t, typ in (("/r1/landmarks/observations", "dhc_interfaces/msg/StereoObservation"),
                   ("/r1/stereo/left/image_raw", "sensor_msgs/msg/Image")):
        w.add_topic(t, typ)
    T = ts.types
    rng = np.random.default_rng(0)
    for k in range(max(n_obs, n_images)):
        hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="map")
        if k < n_obs:
            obs = T["dhc_interfaces/msg/StereoObservation"](
                header=hdr, robot_id="r1", landmark_id=int(k % 3), color="red", raw_pixels=rng.normal(size=3),
                corrected_pixels=rng.normal(size=3), point=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.2),
                covariance=np.eye(3).ravel() * 1e-4,
                rig_pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.3),
                                                     orientation=T["geometry_msgs/msg/Quaternion"](
                                                         x=0.0, y=0.0, z=0.0, w=1.0)))
            w.write("/r1/landmarks/observations", ts.serialize_cdr(obs, "dhc_interfaces/msg/StereoObservation"),
                    T0_NS + 2 * k)
        if k < n_images:
            img = T["sensor_msgs/msg/Image"](header=hdr, height=image_side, width=image_side, encoding="bgr8",
                                             is_bigendian=0, step=3 * image_side,
                                             data=rng.integers(0, 255, 3 * image_side ** 2, dtype=np.uint8))
            w.write("/r1/stereo/left/image_raw", ts.serialize_cdr(img, "sensor_msgs/msg/Image"), T0_NS + 2 * k + 1)
    w.close()
    return path


@pytest.fixture(scope="module")
def reference_mcap(tmp_path_factory):
    bag = synthetic_bag(tmp_path_factory.mktemp("ref") / "bag")
    return next(bag.glob("*.mcap"))


def test_synthetic_reference_bag_is_intact(reference_mcap):
    reader = BagReader(reference_mcap.parent)
    msgs = list(reader.messages())
    assert reader.damage == [] and len(msgs) == 360
    assert len({m.offset for m in msgs}) >= 3          # several chunks
    obs = reader.decode(msgs[0])
    assert obs.robot_id == "r1" and obs.point.y == 2.0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=4))
def test_reader_never_crashes_on_damaged_bags(tmp_path_factory, reference_mcap, cut, flips):
    data0 = reference_mcap.read_bytes()
    data = bytearray(data0)
    intact = [(m.topic, m.data) for m in BagReader(reference_mcap).messages()]
    for pos, value in flips:
        data[min(int(pos * len(data)), len(data) - 1)] = value
    size = int(cut * len(data))
    data = data[:size]
    path = tmp_path_factory.mktemp("damaged") / "x.mcap"
    path.write_bytes(bytes(data))
    reader = BagReader(path)
    msgs = list(reader.messages())
    if not flips and size < len(data0):
        assert reader.damage                              # a cut file is always reported
        assert [(m.topic, m.data) for m in msgs] == intact[:len(msgs)]   # and read as a prefix
        assert all(d.offset <= size for d in reader.damage)
    for m in msgs:
        try:
            reader.decode(m)
        except BagFormatError:
            pass                                          # bad CDR is a typed error, never a crash


def test_not_an_mcap_file_and_empty_bags(tmp_path):
    not_mcap = tmp_path / "garbage.mcap"
    not_mcap.write_bytes(b"this is not an mcap file at all")
    reader = BagReader(not_mcap)
    assert list(reader.messages()) == []
    assert reader.damage == [Damage(str(not_mcap), 0, 0, "bad_magic", reader.damage[0].detail)]
    empty = tmp_path / "empty_bag"
    empty.mkdir()
    with pytest.raises(BagFormatError, match=r"no storage file \(.mcap or .db3"):
        BagReader(empty)
    with pytest.raises(BagFormatError, match="no such file"):
        BagReader(tmp_path / "nope")
    (empty / "metadata.yaml").write_text("{not: [valid")
    (empty / "x.mcap").write_bytes(b"\x89MCAP0\r\n")
    reader = BagReader(empty)
    assert list(reader.messages()) == []
    assert [d.kind for d in reader.damage] == ["metadata", "no_footer"]


def test_bad_cdr_and_unknown_types_are_typed_errors(reference_mcap):
    reader = BagReader(reference_mcap)
    msg = next(iter(reader.messages()))
    import dataclasses
    with pytest.raises(BagFormatError, match="not valid CDR|runs past"):
        reader.decode(dataclasses.replace(msg, data=msg.data[:20]))
    with pytest.raises(BagFormatError, match="encapsulation"):
        reader.decode(dataclasses.replace(msg, data=b"\x07\x07\x00\x00" + msg.data[4:]))
    with pytest.raises(BagFormatError, match="no message definition"):
        reader.decode(dataclasses.replace(msg, msgtype="nope/msg/Nope"))
    # a damaged schema naming a type it does not define: typed error, not a KeyError
    broken = BagReader(reference_mcap)
    list(broken.messages())
    enc, text = broken.schemas["dhc_interfaces/msg/StereoObservation"]
    broken.schemas["dhc_interfaces/msg/StereoObservation"] = (enc, text.replace("MSG: geometry_msgs/Point",
                                                                                 "MSG: geometry_msgs/Poinx"))
    with pytest.raises(BagFormatError, match="StereoObservation"):
        broken.decode(msg)
    # trailing bytes (rclpy's serialize_message over-allocates) are tolerated
    assert reader.decode(dataclasses.replace(msg, data=msg.data + b"\xde\xad\xbe\xef" * 3)).robot_id == "r1"


def test_topic_filter_and_metadata_counts(reference_mcap):
    reader = BagReader(reference_mcap.parent)
    msgs = list(reader.messages(topics={"/r1/landmarks/observations"}))
    assert len(msgs) == 300 and {m.topic for m in msgs} == {"/r1/landmarks/observations"}
    assert reader.damage == []
    assert reader.topic_types() == {"/r1/landmarks/observations": "dhc_interfaces/msg/StereoObservation",
                                    "/r1/stereo/left/image_raw": "sensor_msgs/msg/Image"}
    assert [m.log_time_ns for m in msgs[:3]] == [T0_NS, T0_NS + 2, T0_NS + 4]
