"""bag_recorder over real DDS: custom + standard messages into a rosbag2 MCAP bag, read back
with rosbags AND the mcap reader (metadata, ros2 profile, definitions, QoS, hashes, values)."""
import os
import signal

import numpy as np
import pytest
import yaml

from rosutil import spin_until

N = 12



def _qos(reliable=True, latched=False, depth=10):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _observation(i):
    from dhc_interfaces.msg import StereoObservation
    m = StereoObservation()
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + i, 5
    m.header.frame_id = "map"
    m.robot_id, m.landmark_id, m.color = "r1", i, "red"
    m.raw_pixels = [float(i), i + 0.5, -1.25]
    m.corrected_pixels = [float(i), i + 0.25, -1.0]
    m.point.x, m.point.y, m.point.z = 0.1 * i, -0.2, 0.3
    m.covariance = [float(v) for v in (np.eye(3) * 1e-4 * (i + 1)).ravel()]
    m.rig_pose.orientation.w = 1.0
    return m


def _estimates(i):
    from dhc_interfaces.msg import LandmarkEstimate, LandmarkEstimateArray
    msg = LandmarkEstimateArray()
    msg.robot_id = "r1"
    for k in range(2):
        e = LandmarkEstimate()
        e.landmark_id, e.color = k, ("red", "blue")[k]
        e.position.x = i + 0.5 * k
        e.covariance = [0.01] * 9
        e.n_observations = i
        e.observers = ["r1"] * (i % 3)
        msg.estimates.append(e)
    return msg


def _image(i):
    from sensor_msgs.msg import Image
    m = Image()
    m.header.stamp.sec = i
    m.height, m.width, m.encoding, m.step = 3, 4, "bgr8", 12
    m.data = bytes((i + j) % 256 for j in range(36))
    return m


@pytest.fixture
def publishers(ros):
    """Publishers of our custom and of standard messages; the latched task is published now."""
    from dhc_interfaces.msg import LandmarkEstimateArray, NavigationTask, StereoObservation
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import Image
    from std_msgs.msg import String
    pubs = {
        "/r1/auction/task": ros.create_publisher(NavigationTask, "/r1/auction/task", _qos(latched=True, depth=1)),
        "/r1/landmarks/observations": ros.create_publisher(StereoObservation, "/r1/landmarks/observations", _qos()),
        "/r1/landmarks/estimates": ros.create_publisher(LandmarkEstimateArray, "/r1/landmarks/estimates", _qos()),
        "/r1/stereo/left/image_raw": ros.create_publisher(Image, "/r1/stereo/left/image_raw", _qos(depth=5)),
        "/r1/mocap/pose": ros.create_publisher(PoseStamped, "/r1/mocap/pose", _qos()),
        "/chatter": ros.create_publisher(String, "/chatter", _qos(reliable=False)),
    }
    task = NavigationTask()
    task.sequence, task.mode, task.cluster_id, task.entry_index = 7, NavigationTask.MODE_TRANSIT, 3, 1
    task.target.x, task.target.y = 1.5, -0.25
    pubs["/r1/auction/task"].publish(task)        # before the recorder exists: latched
    return pubs


def _publish_all(ros, pubs):
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String
    for i in range(N):
        pubs["/r1/landmarks/observations"].publish(_observation(i))
        pubs["/r1/landmarks/estimates"].publish(_estimates(i))
        pubs["/r1/stereo/left/image_raw"].publish(_image(i))
        p = PoseStamped()
        p.pose.position.x, p.pose.orientation.w = 0.01 * i, 1.0
        pubs["/r1/mocap/pose"].publish(p)
        pubs["/chatter"].publish(String(data=f"hello {i}"))
        spin_until(ros, lambda: False, 0.03)


def _recorded(bag):
    """Per-topic message counts of what the recorder has flushed to its (open) bag so far."""
    from dhc_replay.bag_reader import BagReader
    counts = {}
    try:
        reader = BagReader(bag)
        for m in reader.messages():
            counts[m.topic] = counts.get(m.topic, 0) + 1
    except Exception:          # nothing flushed yet / half-written chunk: not there yet
        return {}
    return counts


def _wait_recorded(ros, bag, expected, proc, timeout=60):
    """Spin until the bag on disk holds at least ``expected`` ({topic: count}) messages."""
    ok = spin_until(ros, lambda: all(_recorded(bag).get(t, 0) >= n for t, n in expected.items()), timeout,
                    step_s=0.2)
    assert ok, (_recorded(bag), proc.log())


def _wait_subscribed(ros, pubs, topics, proc, timeout=30):
    ok = spin_until(ros, lambda: all(pubs[t].get_subscription_count() > 0 for t in topics), timeout)
    assert ok, proc.log()


def test_records_custom_and_standard_messages(ros, publishers, tmp_path, start_node):
    from dhc_recorder.typedefs import TypeLibrary
    bag = tmp_path / "run" / "bag"
    proc = start_node("dhc_recorder", "bag_recorder", "/",
                       {"output_dir": str(bag), "exclude": "['^/rosout$', 'parameter_events']",
                        "flush_period_s": 0.2}, tmp_path)
    _wait_subscribed(ros, publishers, list(publishers), proc)
    _wait_recorded(ros, bag, {"/r1/auction/task": 1}, proc)        # the latched task arrived
    hashes = {t: str(ros.get_publishers_info_by_topic(t)[0].topic_type_hash) for t in publishers}
    _publish_all(ros, publishers)
    _wait_recorded(ros, bag, {t: N for t in ("/r1/landmarks/observations", "/r1/landmarks/estimates",
                                             "/r1/stereo/left/image_raw", "/r1/mocap/pose")}, proc)
    assert proc.stop() == 0, proc.log()
    assert "bag closed" in proc.log()

    # ---- metadata.yaml (rosbag2 layout) ---------------------------------------------------
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    assert meta["relative_file_paths"] == ["bag.mcap"] and (bag / "bag.mcap").is_file()
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(topics) == set(publishers)               # /rosout and /parameter_events excluded
    counts = {t: v["message_count"] for t, v in topics.items()}
    assert counts["/r1/auction/task"] == 1
    for t in ("/r1/landmarks/observations", "/r1/landmarks/estimates", "/r1/stereo/left/image_raw",
              "/r1/mocap/pose"):
        assert counts[t] == N, (t, counts)
    assert counts["/chatter"] >= N - 2                  # best effort
    assert meta["message_count"] == sum(counts.values())
    lib = TypeLibrary()
    for t, v in topics.items():
        md = v["topic_metadata"]
        assert md["serialization_format"] == "cdr"
        assert md["type_description_hash"] == hashes[t] == lib.definition(md["type"])[1]
        (offered,) = md["offered_qos_profiles"]
        assert offered["reliability"] == ("best_effort" if t == "/chatter" else "reliable")
        assert offered["durability"] == ("transient_local" if t == "/r1/auction/task" else "volatile")
    assert topics["/r1/landmarks/observations"]["topic_metadata"]["type"] == "dhc_interfaces/msg/StereoObservation"

    # ---- rosbags reader ---------------------------------------------------------------------
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        store = get_typestore(Stores.EMPTY)
        types = {}
        for c in conns.values():
            assert c.msgdef.data and c.digest == hashes[c.topic]
            assert c.ext.offered_qos_profiles
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        store.register(types)
        obs_def = conns["/r1/landmarks/observations"].msgdef.data
        assert "MSG: std_msgs/Header" in obs_def and "MSG: geometry_msgs/Pose" in obs_def
        got = {}
        for c, stamp, raw in reader.messages():
            got.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    obs = got["/r1/landmarks/observations"]
    for i, m in enumerate(obs):
        ref = _observation(i)
        assert (m.landmark_id, m.robot_id, m.color, m.header.stamp.sec) == (i, "r1", "red", 1000 + i)
        assert m.raw_pixels.tolist() == list(ref.raw_pixels) and m.covariance.tolist() == list(ref.covariance)
        assert (m.point.x, m.point.y, m.point.z) == (ref.point.x, ref.point.y, ref.point.z)
    est = got["/r1/landmarks/estimates"][5]
    assert [e.position.x for e in est.estimates] == [5.0, 5.5] and est.estimates[1].observers == ["r1"] * 2
    img = got["/r1/stereo/left/image_raw"][3]
    assert (img.height, img.width, img.encoding) == (3, 4, "bgr8") and bytes(img.data) == bytes(_image(3).data)
    (task,) = got["/r1/auction/task"]
    assert (task.sequence, task.cluster_id, task.entry_index, task.target.x, task.target.y) == (7, 3, 1, 1.5, -0.25)

    # ---- mcap reader (ros2 profile, schemas, channel metadata, decoded values) ---------------
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(bag / "bag.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas["dhc_interfaces/msg/StereoObservation"].encoding == "ros2msg"
        assert b"MSG: builtin_interfaces/Time" in schemas["dhc_interfaces/msg/LandmarkEstimateArray"].data
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] in ("reliable", "best_effort")
        decoded = {}
        for schema, channel, message, ros_msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(ros_msg)
    assert [m.landmark_id for m in decoded["/r1/landmarks/observations"]] == list(range(N))
    assert list(decoded["/r1/landmarks/observations"][4].corrected_pixels) == [4.0, 4.25, -1.0]
    assert decoded["/r1/landmarks/estimates"][7].estimates[0].n_observations == 7
    assert decoded["/chatter"][-1].data.startswith("hello")


def test_topic_selection_and_sigterm(ros, publishers, tmp_path, start_node):
    bag = tmp_path / "bag"
    proc = start_node("dhc_recorder", "bag_recorder", "/",
                       {"output_dir": str(bag), "topics": "['/r1/landmarks/observations', '/r1/auction/task']",
                        "flush_period_s": 0.2}, tmp_path)
    _wait_subscribed(ros, publishers, ["/r1/landmarks/observations", "/r1/auction/task"], proc)
    _publish_all(ros, publishers)
    _wait_recorded(ros, bag, {"/r1/landmarks/observations": N, "/r1/auction/task": 1}, proc)
    os.killpg(proc.proc.pid, signal.SIGTERM)
    assert proc.proc.wait(15) == 0, proc.log()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {"/r1/landmarks/observations": N, "/r1/auction/task": 1}
    assert publishers["/chatter"].get_subscription_count() == 0


def test_killed_recorder_leaves_a_readable_bag(ros, publishers, tmp_path, start_node):
    from dhc_replay.bag_reader import BagReader
    bag = tmp_path / "bag"
    proc = start_node("dhc_recorder", "bag_recorder", "/",
                       {"output_dir": str(bag), "topics": "['/r1/landmarks/observations']",
                        "flush_period_s": 0.2}, tmp_path)
    _wait_subscribed(ros, publishers, ["/r1/landmarks/observations"], proc)
    _publish_all(ros, publishers)
    _wait_recorded(ros, bag, {"/r1/landmarks/observations": N}, proc)   # everything is on disk
    os.killpg(proc.proc.pid, signal.SIGKILL)
    proc.proc.wait(10)
    assert not (bag / "metadata.yaml").exists()
    reader = BagReader(bag)
    msgs = list(reader.messages())
    assert [reader.decode(m).landmark_id for m in msgs] == list(range(N))
    assert {d.kind for d in reader.damage} == {"metadata", "no_footer"}


def test_bad_parameters_are_rejected(ros, tmp_path, start_node):
    bag = tmp_path / "bag"
    bag.mkdir()
    proc = start_node("dhc_recorder", "bag_recorder", "/", {"output_dir": str(bag)}, tmp_path)
    assert proc.proc.wait(30) != 0
    assert "exists already" in proc.log()
    proc2 = start_node("dhc_recorder", "bag_recorder", "/r2",
                        {"output_dir": str(tmp_path / "b2"), "exclude": "['([']"}, tmp_path)
    assert proc2.proc.wait(30) != 0
    assert "invalid regular expression" in proc2.log()
    proc.stop()
    proc2.stop()


def test_expected_topics_catch_the_first_message(ros, tmp_path, start_node):
    """A topic published right after its publisher appears: discovery is off (1000 s), only
    the expected-topic subscription made at start can record its first message."""
    from dhc_interfaces.msg import NavigationTask, StereoObservation
    from dhc_recorder.launch_spec import robot_topics
    bag = tmp_path / "bag"
    expected = [e for e in robot_topics(["r1"]) if e.split()[0] in ("/r1/landmarks/observations",
                                                                    "/r1/auction/task")]
    assert expected == ["/r1/landmarks/observations dhc_interfaces/msg/StereoObservation",
                        "/r1/auction/task dhc_interfaces/msg/NavigationTask latched"]
    proc = start_node("dhc_recorder", "bag_recorder", "/",
                       {"output_dir": str(bag), "discovery_period_s": 1000.0, "flush_period_s": 0.2,
                        "expected_topics": str(expected + ["/r1/nothing std_msgs/msg/String"])}, tmp_path)
    assert spin_until(ros, lambda: "(expected)" in proc.log() and "/r1/nothing" in proc.log(), 30), proc.log()
    obs_pub = ros.create_publisher(StereoObservation, "/r1/landmarks/observations", _qos())
    task_pub = ros.create_publisher(NavigationTask, "/r1/auction/task", _qos(latched=True, depth=1))
    assert spin_until(ros, lambda: obs_pub.get_subscription_count() > 0 and task_pub.get_subscription_count() > 0,
                      15), proc.log()
    obs_pub.publish(_observation(0))                 # the very first message
    task = NavigationTask()
    task.sequence = 3
    task_pub.publish(task)
    _wait_recorded(ros, bag, {"/r1/landmarks/observations": 1, "/r1/auction/task": 1}, proc)
    assert proc.stop() == 0, proc.log()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    # the start-up discovery only saw the recorder's own /rosout and /parameter_events;
    # /r1/nothing was never published: no connection
    assert set(topics) - {"/rosout", "/parameter_events"} == {"/r1/landmarks/observations", "/r1/auction/task"}
    assert topics["/r1/landmarks/observations"]["message_count"] == 1
    assert topics["/r1/auction/task"]["message_count"] == 1
    md = topics["/r1/auction/task"]["topic_metadata"]
    assert md["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert md["type_description_hash"] == str(ros.get_publishers_info_by_topic("/r1/auction/task")[0].topic_type_hash)
    from dhc_replay.bag_reader import BagReader
    reader = BagReader(bag)
    (obs,) = [reader.decode(m) for m in reader.messages(topics={"/r1/landmarks/observations"})]
    assert obs.landmark_id == 0 and list(obs.raw_pixels) == [0.0, 0.5, -1.25]
    bad = start_node("dhc_recorder", "bag_recorder", "/r3",
                      {"output_dir": str(tmp_path / "b3"), "expected_topics": "['/only_a_topic']"}, tmp_path)
    assert bad.proc.wait(30) != 0 and "is not 'TOPIC TYPE [latched]'" in bad.log()
    bad.stop()
