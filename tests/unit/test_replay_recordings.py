"""dhc-replay on the recordings a lab makes itself: every row of issue 16's table.

Each bag is first recorded by driving the REAL triangulation_kf node code (as in
test_replay.py), then re-written with ``rosbags`` (not our writer) in the form a lab's
own recording takes: SQLite3 storage, file / message / chunk compression, renamed or
un-namespaced topics, motion capture from another node, wheel joints before the pan
joint, CompressedImage, the stereo driver's camera_info, a moved run directory. The
replay must reproduce the node's estimates, or say why it cannot and exit non-zero.
"""
import math
import shutil

import numpy as np
import pytest
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from dhc_replay import replay as replay_cli
from dhc_replay.bag_reader import BagReader
from dhc_replay.engine import replay_bag
from dhc_replay.topics import TopicMap

from test_replay import ROBOT, STATIONS, patch_bundle, record_run

TOL = 1e-9
#: The demo's camera: not the node's default 60 deg field of view.
DEMO_CAMERA = {"ideal_fov_deg": 54.18, "downsample": 20}


def _typestore(reader):
    """Jazzy types plus every definition embedded in ``reader``'s bag (dhc_interfaces)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    for msgtype, (_, text) in reader.schemas.items():
        if msgtype not in ts.fielddefs:
            ts.register({k: v for k, v in get_types_from_msg(text, msgtype).items() if k not in ts.fielddefs})
    return ts


def _deserialize(ts, data, msgtype):
    """rosbags deserialization that, like rosbag2 readers, ignores rclpy's trailing padding."""
    msgdef = ts.get_msgdef(msgtype)
    value, _ = msgdef.deserialize_cdr_le(data[4:], 0, msgdef.cls, ts)
    return value


def rewrite(src, dst, storage="mcap", compression=None, rename=None, drop=(), transform=None, camera_info=None,
            retime=None):
    """Copy bag ``src`` to ``dst`` with rosbags' Writer.

    rename(topic) -> new topic; drop: topics left out; transform(topic, msgtype, msg, ts)
    -> (msgtype, msg) or None (msg decoded with the rosbags typestore); camera_info:
    (left dict, right dict) written once on the renamed ``stereo/*/camera_info`` topics;
    retime(topic, log_time_ns) -> the receive time written.
    """
    reader = BagReader(src)
    msgs = list(reader.messages())
    ts = _typestore(reader)
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    writer = Writer(dst, version=9, storage_plugin=plugin)
    if compression is not None:
        writer.set_compression(compression, CompressionFormat.ZSTD)
    rename = rename or (lambda t: t)
    conns = {}
    with writer:
        def conn(topic, msgtype):
            if (topic, msgtype) not in conns:
                conns[(topic, msgtype)] = writer.add_connection(topic, msgtype, typestore=ts)
            return conns[(topic, msgtype)]
        if camera_info is not None:
            t0 = msgs[0].log_time_ns
            for side, info in zip(("left", "right"), camera_info):
                m = ts.types["sensor_msgs/msg/CameraInfo"]
                hdr = ts.types["std_msgs/msg/Header"](ts.types["builtin_interfaces/msg/Time"](0, 0), "stereo_optical")
                roi = ts.types["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
                msg = m(hdr, info["height"], info["width"], info["distortion_model"], np.array(info["d"]),
                        np.array(info["k"]), np.array(info["r"]), np.array(info["p"]), 0, 0, roi)
                topic = rename(f"/{ROBOT}/stereo/{side}/camera_info")
                writer.write(conn(topic, "sensor_msgs/msg/CameraInfo"), t0,
                             ts.serialize_cdr(msg, "sensor_msgs/msg/CameraInfo"))
        for m in msgs:
            if m.topic in drop:
                continue
            msgtype, data = m.msgtype, m.data
            if transform is not None:
                out = transform(m.topic, msgtype, _deserialize(ts, data, msgtype), ts)
                if out is None:
                    continue
                msgtype, msg = out
                data = ts.serialize_cdr(msg, msgtype)
            t = m.log_time_ns if retime is None else retime(m.topic, m.log_time_ns)
            writer.write(conn(rename(m.topic), msgtype), t, data)
    return dst


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """A recording with the demo's camera: (run dir, bag, node estimator, camera_info dicts)."""
    from domain_lease import DomainLease
    lease = DomainLease()
    mp = pytest.MonkeyPatch()
    mp.setenv("ROS_DOMAIN_ID", str(lease.domain_id))
    mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        run = tmp_path_factory.mktemp("demo") / "run"
        bag, est, _ = record_run(run, params=DEMO_CAMERA)
    finally:
        mp.undo()
        lease.release()
    return run, bag, est


@pytest.fixture(scope="module")
def infos(demo):
    from dhc_hardware.factory import stereo_calibration
    from dhc_replay.estimator_setup import node_parameter_defaults
    params = dict(node_parameter_defaults(), **DEMO_CAMERA)
    return stereo_calibration(params).to_camera_info_dicts()


def _node(est):
    return {int(i): (m, c, n) for i, _, m, c, n, _ in est.estimates()}


def assert_reproduces(res, est):
    """The replay's filters equal the node's (and the recorded ones, if recorded)."""
    assert res.fused >= 6 and res.pairs == len(STATIONS)
    for lid, (m, c, n) in _node(est).items():
        e = res.estimates[lid]
        assert np.max(np.abs(np.subtract(e["mean"], m))) <= TOL
        assert np.max(np.abs(np.subtract(e["covariance"], c.ravel()))) <= TOL
        assert e["n_observations"] == n
    if res.recorded is not None:
        assert res.matches_recorded(TOL), res.differences()


# ----------------------------------------------------------------------------- the demo's own bag
def test_demo_bag_images_mode(demo, capsys):
    run, bag, est = demo
    res = replay_bag(bag)
    assert res.mode == "images" and not res.warnings and not res.pair_differences
    assert_reproduces(res, est)
    assert replay_cli.main([str(bag)]) == 0


def test_pose_received_later_than_the_nodes_wait(demo, tmp_path, capsys):
    """Poses received by the recorder 5 s after the images: the decision is taken from the
    stamps (what the node waited for), not from the recorder's receive times."""
    run, bag, est = demo
    target = rewrite(bag, run / "bag_late_pose",
                     retime=lambda t, log: log + 5_000_000_000 if t.endswith("mocap/pose") else log)
    res = replay_bag(target)
    assert not res.skipped and not res.pair_differences
    assert_reproduces(res, est)


def test_inputs_missing_from_the_bag_are_named(demo, tmp_path, capsys):
    """The recorder missed the last station's joint_states (the robot had them): the replay
    cannot decide that pair like the node (inputs_late) and names it."""
    from test_replay import T0_NS
    run, bag, est = demo
    last = T0_NS + len(STATIONS) * 1_000_000_000

    def drop(topic, msgtype, msg, ts):
        if msgtype == "sensor_msgs/msg/JointState" and msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec \
                >= last - 300_000_000:
            return None
        return msgtype, msg
    end = max(m.log_time_ns for m in BagReader(bag).messages() if m.topic.endswith("image_raw"))
    # the bag goes on for 3 s after the last pair (the robot's last estimates)
    target = rewrite(bag, run / "bag_no_last_pan", transform=drop,
                     retime=lambda t, log: log + 3_000_000_000 if log > end else log)
    res = replay_bag(target)
    assert res.skipped == {"inputs_late": 1}
    (d,) = res.pair_differences
    assert d["stamp_ns"] == last and d["recorded"] and not d["replayed"]
    assert "no joint_states pan stamped at or after the pair in the bag" in d["reason"]
    assert "the recorder missed messages" in d["reason"]
    assert replay_cli.main([str(target)]) == 1
    assert f"pair {last // 10 ** 9}.000000000: replay fused nothing" in capsys.readouterr().out


def _restamp_pose(bag, dst, station, new_offset_ms):
    """Copy ``bag`` with the mocap pose stamped at ``station``'s capture re-stamped by
    ``new_offset_ms`` (None: left out), as a bag that lost or shifted one sample."""
    from test_replay import T0_NS
    t_cap = T0_NS + (station + 1) * 1_000_000_000

    def edit(topic, msgtype, msg, ts):
        if msgtype == "geometry_msgs/msg/PoseStamped" and \
                msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == t_cap:
            if new_offset_ms is None:
                return None
            t = t_cap + new_offset_ms * 1_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = t // 10 ** 9, t % 10 ** 9
        return msgtype, msg
    return rewrite(bag, dst, transform=edit), t_cap


def test_a_pose_the_recorder_lost_is_named_with_its_pair(demo, capsys):
    """The robot fused station 2 with the pose stamped at the capture, which the bag lacks:
    the replay takes the one 100 ms older, and names the pair and the lost sample."""
    run, bag, est = demo
    target, t_cap = _restamp_pose(bag, run / "bag_lost_pose", 2, None)
    res = replay_bag(target)
    assert not res.matches_recorded(TOL)
    (d,) = res.pair_differences
    assert d["stamp_ns"] == t_cap and d["replayed"] == d["recorded"] != []
    assert "the robot used a mocap/pose sample that is not in the bag (the recorder lost it" in d["reason"]
    assert replay_cli.main([str(target)]) == 1
    assert f"pair {t_cap // 10 ** 9}.000000000: replay fused" in capsys.readouterr().out


def test_a_pose_the_robot_did_not_have_is_named_with_its_pair(demo):
    """In the bag the robot's pose of station 2 appears 150 ms before the capture and the
    -100 ms sample is newer: the replay uses that one; the robot, which used the other, is
    named as having used a sample 150 ms old while the bag holds 1 newer one."""
    run, bag, est = demo
    target, t_cap = _restamp_pose(bag, run / "bag_older_pose", 2, -150)
    res = replay_bag(target)
    assert not res.matches_recorded(TOL)
    (d,) = res.pair_differences
    assert d["stamp_ns"] == t_cap
    assert ("the robot used the mocap/pose stamped 150.0 ms before the image, while the bag holds 1 newer "
            "sample(s) at or before it: the robot's pose subscription lost them") in d["reason"]
    assert "rig pose" in d["reason"] and "mm apart" in d["reason"]


# ----------------------------------------------------------------------------- storage and compression
@pytest.mark.parametrize("storage,compression", [
    ("sqlite3", None), ("sqlite3", CompressionMode.FILE), ("sqlite3", CompressionMode.MESSAGE),
    ("mcap", CompressionMode.FILE), ("mcap", CompressionMode.MESSAGE), ("mcap", CompressionMode.STORAGE)])
def test_storage_plugins_and_compression(demo, tmp_path, storage, compression, capsys):
    run, bag, est = demo
    target = run / f"bag_{storage}_{compression.name.lower() if compression else 'plain'}"
    shutil.rmtree(target, ignore_errors=True)
    rewrite(bag, target, storage=storage, compression=compression)
    reader = BagReader(target)
    assert reader.storage == storage
    if compression in (CompressionMode.FILE, CompressionMode.MESSAGE):
        assert reader.compression_mode == compression.name.lower()
    res = replay_bag(target)
    assert not res.damage and res.decode_errors == 0 and not res.warnings
    assert_reproduces(res, est)
    assert replay_cli.main([str(target)]) == 0
    if storage == "sqlite3" and compression is None:
        db3 = next(target.glob("*.db3"))            # the storage file given directly
        res = replay_bag(db3)
        assert res.robot == ROBOT
        assert_reproduces(res, est)


def test_unknown_storage_names_the_plugin(demo, tmp_path, capsys):
    run, bag, _ = demo
    target = tmp_path / "bag"
    shutil.copytree(bag, target)
    meta = target / "metadata.yaml"
    meta.write_text(meta.read_text().replace("storage_identifier: mcap", "storage_identifier: rosbag_v2"))
    assert replay_cli.main([str(target)]) == 2
    assert "storage plugin 'rosbag_v2' is not supported" in capsys.readouterr().err


# ----------------------------------------------------------------------------- camera from camera_info
def test_standard_topics_only_no_run_dir(demo, infos, tmp_path, capsys):
    """Only standard topics, --bundle given, no params: the camera is the bag's camera_info."""
    run, bag, est = demo
    target = rewrite(bag, tmp_path / "bag", camera_info=infos,
                     drop={f"/{ROBOT}/landmarks/observations", f"/{ROBOT}/landmarks/estimates"})
    with pytest.MonkeyPatch.context() as mp:
        patch_bundle(mp)
        res = replay_bag(target, bundle="lab/bundle")
        assert res.camera_source.startswith("camera_info of the bag")
        assert any("no params file" in w for w in res.warnings)
        assert_reproduces(res, est)
        # never silently: exit 3 unless --allow-defaults
        assert replay_cli.main([str(target), "--bundle", "lab/bundle"]) == 3
        out = capsys.readouterr()
        assert "WARNING no params file r1__triangulation_kf.yaml" in out.out
        assert replay_cli.main([str(target), "--bundle", "lab/bundle", "--allow-defaults"]) == 0
        # the node defaults' camera (60 deg) instead would be wrong, by how much:
        wrong = replay_bag(target, bundle="lab/bundle", camera="params")
    err = max(np.max(np.abs(np.subtract(wrong.estimates[i]["mean"], m))) for i, (m, _, _) in _node(est).items())
    assert err > 0.005


def test_camera_info_that_contradicts_the_parameters(demo, infos, tmp_path, capsys):
    run, bag, est = demo
    target = rewrite(bag, tmp_path / "run" / "bag", camera_info=infos)
    pdir = tmp_path / "run" / "params"
    shutil.copytree(run / "params", pdir)
    pfile = pdir / f"{ROBOT}__triangulation_kf.yaml"
    pfile.write_text(pfile.read_text().replace("ideal_fov_deg: 54.18", "ideal_fov_deg: 60.0"))
    res = replay_bag(target)
    assert any("camera_info disagrees with the parameters" in w for w in res.warnings)
    assert replay_cli.main([str(target)]) == 1            # and the estimates differ
    assert "WARNING the bag's camera_info disagrees" in capsys.readouterr().out
    res = replay_bag(target, camera="bag")
    assert_reproduces(res, est)


# ----------------------------------------------------------------------------- topic mapping
def test_topics_renamed_with_params_next_to_it(demo, tmp_path, capsys):
    run, bag, est = demo
    target = rewrite(bag, tmp_path / "run" / "bag", rename=lambda t: t.replace(f"/{ROBOT}/", "/robot1/", 1))
    shutil.copytree(run / "params", tmp_path / "run" / "params")
    res = replay_bag(target)                     # robot 'robot1': no params file of that name
    assert res.robot == "robot1" and res.namespace == "/robot1"
    assert any("no params file robot1__triangulation_kf.yaml" in w and "params of ['r1']" in w for w in res.warnings)
    assert replay_cli.main([str(target)]) != 0
    res = replay_bag(target, robot=ROBOT, namespace="/robot1")
    assert not res.warnings and res.params_source.endswith("params/r1__triangulation_kf.yaml")
    assert_reproduces(res, est)
    assert replay_cli.main([str(target), "--robot", ROBOT, "--namespace", "/robot1"]) == 0


def test_no_namespace(demo, tmp_path, capsys):
    run, bag, est = demo
    target = rewrite(bag, tmp_path / "run" / "bag", rename=lambda t: t.replace(f"/{ROBOT}/", "/", 1))
    shutil.copytree(run / "params", tmp_path / "run" / "params")
    res = replay_bag(target, robot=ROBOT, namespace="")
    assert res.namespace == "" and res.topics["left"] == "/stereo/left/image_raw"
    assert not res.warnings
    assert_reproduces(res, est)
    assert replay_cli.main([str(target), "--robot", ROBOT, "--namespace", ""]) == 0
    res = replay_bag(target)              # found at the root; named by the robot_id it recorded
    assert res.robot == ROBOT and res.namespace == "" and not res.warnings
    assert_reproduces(res, est)


def test_camera_topics_and_mocap_from_another_node(demo, tmp_path, capsys):
    run, bag, est = demo

    def rename(t):
        return (t.replace("/stereo/", "/camera/") if "/stereo/" in t
                else "/vrpn_client_node/r1/pose" if t.endswith("mocap/pose") else t)
    target = rewrite(bag, tmp_path / "run" / "bag", rename=rename)
    shutil.copytree(run / "params", tmp_path / "run" / "params")
    # unmapped: the cause is named
    res = replay_bag(target, robot=ROBOT, topic_map=TopicMap.from_options(left="camera/left/image_raw",
                                                                           right="camera/right/image_raw"))
    assert res.fused == 0 and res.skipped == {"no_pose": len(STATIONS)}
    assert any("no messages on /r1/mocap/pose" in w and "/vrpn_client_node/r1/pose" in w for w in res.warnings)
    assert any(w.startswith("0 observations fused") for w in res.warnings)
    args = [str(target), "--robot", ROBOT, "--left-image", "camera/left/image_raw",
            "--right-image", "camera/right/image_raw"]
    assert replay_cli.main(args) == 1                     # differs from the recorded estimates
    capsys.readouterr()
    assert replay_cli.main(args + ["--pose", "/vrpn_client_node/r1/pose"]) == 0
    res = replay_bag(target, robot=ROBOT, topic_map=TopicMap.from_options(
        left="camera/left/image_raw", right="camera/right/image_raw", pose="/vrpn_client_node/r1/pose"))
    assert_reproduces(res, est)


def test_joint_states_with_wheel_joints_first(demo, tmp_path, capsys):
    run, bag, est = demo

    def wheels(name):
        def transform(topic, msgtype, msg, ts):
            if msgtype == "sensor_msgs/msg/JointState":
                msg.name = ["wheel_left_joint", "wheel_right_joint", name]
                msg.position = np.array([12.5, -3.25, msg.position[0]])
                msg.velocity = msg.effort = np.zeros(0)
            return msgtype, msg
        return transform
    target = rewrite(bag, tmp_path / "run" / "bag", transform=wheels("pan_joint"))
    shutil.copytree(run / "params", tmp_path / "run" / "params")
    res = replay_bag(target)
    assert not res.warnings
    assert_reproduces(res, est)
    # another name for the pan joint: named in the warning, then mapped
    other = rewrite(bag, tmp_path / "run2" / "bag", transform=wheels("servo_pan"))
    shutil.copytree(run / "params", tmp_path / "run2" / "params")
    res = replay_bag(other)
    assert res.fused == 0
    assert any("no joint named 'pan_joint'" in w and "servo_pan" in w for w in res.warnings)
    assert replay_cli.main([str(other)]) != 0
    assert replay_cli.main([str(other), "--pan-joint", "servo_pan"]) == 0
    assert_reproduces(replay_bag(other, pan_joint="servo_pan"), est)


def test_compressed_images(demo, tmp_path, capsys):
    import cv2
    run, bag, est = demo

    def compress(fmt):
        def transform(topic, msgtype, msg, ts):
            if msgtype != "sensor_msgs/msg/Image":
                return msgtype, msg
            img = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width, 3)
            ok, buf = cv2.imencode(f".{fmt}", img)
            assert ok
            out = ts.types["sensor_msgs/msg/CompressedImage"](msg.header, f"bgr8; {fmt} compressed bgr8",
                                                              np.frombuffer(buf.tobytes(), np.uint8))
            return "sensor_msgs/msg/CompressedImage", out
        return transform
    rename = (lambda t: t + "/compressed" if t.endswith("image_raw") else t)
    target = rewrite(bag, tmp_path / "run" / "bag", transform=compress("png"), rename=rename)
    shutil.copytree(run / "params", tmp_path / "run" / "params")
    res = replay_bag(target)                 # image_raw/compressed found for image_raw
    assert res.topics["left"] == f"/{ROBOT}/stereo/left/image_raw/compressed"
    assert_reproduces(res, est)              # PNG is lossless: bit for bit
    assert replay_cli.main([str(target)]) == 0
    lossy = rewrite(bag, tmp_path / "run3" / "bag", transform=compress("jpg"))
    shutil.copytree(run / "params", tmp_path / "run3" / "params")
    res = replay_bag(lossy)
    assert res.pairs == len(STATIONS) and res.fused >= 6 and not res.skipped
    for lid, (m, _, _) in _node(est).items():  # JPEG: close to the raw images' estimates
        assert np.linalg.norm(np.subtract(res.estimates[lid]["mean"], m)) < 0.01


# ----------------------------------------------------------------------------- run directories
def test_moved_run_directory(tmp_path, ros_domain, capsys):
    """Paths inside the run are written relative (launcher), so a moved run replays."""
    from dhc_hardware.camera.calibration import StereoCalibration
    run = tmp_path / "lab" / "run"
    (run / "calibration").mkdir(parents=True)
    StereoCalibration.ideal(1280, 1024, 54.18, 0.12).save_ros_yaml(run / "calibration")
    bag, est, _ = record_run(run, params={"calibration_dir": str(run / "calibration"), "downsample": 20},
                             relative=True)
    text = (run / "params" / f"{ROBOT}__triangulation_kf.yaml").read_text()
    assert "calibration_dir: calibration\n" in text and str(run) not in text
    moved = tmp_path / "elsewhere" / "copy"
    moved.parent.mkdir()
    shutil.move(str(run), str(moved))
    res = replay_bag(moved / "bag")
    assert not res.warnings and res.camera_source == f"calibration_dir {moved / 'calibration'}"
    assert_reproduces(res, est)
    assert replay_cli.main(["--run-dir", str(moved)]) == 0
    # the bag somewhere else, the run directory named
    alone = tmp_path / "bag_alone"
    shutil.move(str(moved / "bag"), str(alone))
    res = replay_bag(alone, run_dir=moved)
    assert not res.warnings
    assert_reproduces(res, est)
    assert replay_cli.main([str(alone), "--run-dir", str(moved)]) == 0


def test_old_run_with_absolute_paths_is_rebased_with_a_warning(tmp_path, ros_domain):
    from dhc_hardware.camera.calibration import StereoCalibration
    run = tmp_path / "lab" / "run"
    (run / "calibration").mkdir(parents=True)
    StereoCalibration.ideal(1280, 1024, 54.18, 0.12).save_ros_yaml(run / "calibration")
    bag, est, _ = record_run(run, params={"calibration_dir": str(run / "calibration"), "downsample": 20})
    moved = tmp_path / "moved"
    shutil.move(str(run), str(moved))
    res = replay_bag(moved / "bag")
    assert any("does not exist; using" in w and "moved" in w for w in res.warnings)
    assert_reproduces(res, est)


def test_run_relative_parameters():
    from dhc_bringup.team import run_relative_parameters
    got = run_relative_parameters({"a": "/runs/x/bundle", "b": "/other/bias.yaml", "c": "r1", "d": 3,
                                   "e": "/runs/x"}, "/runs/x")
    assert got == {"a": "bundle", "b": "/other/bias.yaml", "c": "r1", "d": 3, "e": "."}


def test_supervisor_runs_nodes_in_the_run_directory(tmp_path, monkeypatch):
    from dhc_bringup import launcher
    from dhc_bringup.team import NodeSpec
    seen = {}

    def popen(cmd, **kw):
        seen.update(kw, cmd=cmd)
        return type("P", (), {"pid": 1, "poll": lambda self: None})()
    monkeypatch.setattr(launcher.subprocess, "Popen", popen)
    run = tmp_path / "run"
    (run / "logs").mkdir(parents=True)
    spec = NodeSpec("dhc_triangulation", "triangulation_kf", "triangulation_kf", "/r1",
                    {"bundle_path": str(run / "bundle"), "bias_file": str(run / "calibration" / "b.yaml")})
    launcher.Supervisor([spec], run)._spawn(spec, "/bin/true")
    assert seen["cwd"] == str(run)
    text = (run / "params" / "r1__triangulation_kf.yaml").read_text()
    assert "bundle_path: bundle" in text and "bias_file: calibration/b.yaml" in text
    assert seen["cmd"][-1] == str((run / "params" / "r1__triangulation_kf.yaml").resolve())
