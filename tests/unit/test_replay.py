"""dhc-replay: a recorded run replayed through LandmarkEstimator reproduces the recorded estimates.

The bag is made by the REAL triangulation_kf node code: a TriangulationKf node (never
spun) is fed rendered stereo pairs (SyntheticStereoRenderer), noisy motion-capture poses
and pan angles through its subscription callbacks; every message it receives and every
observation / estimate it publishes is serialized and written to a rosbag2 MCAP bag
with the recorder's BagWriter, next to the params file the launcher would write. Any
drift between the node's set-up and dhc-replay's therefore shows up here.
"""
import json
import math
import shutil
import sys
import types

import numpy as np
import pytest

from dhc_hardware.errors import HardwareConfigError

from dhc_replay import replay as replay_cli
from dhc_replay.bag_reader import BagReader
from dhc_replay.engine import replay_bag

ROBOT = "r1"
COLORS = ("red", "blue", "green")
IDS = (4, 7, 9)
TRUTH = np.array([[0.55, 0.10, 0.20], [0.45, -0.32, 0.22], [0.12, 0.58, 0.18]])
PRIOR = TRUTH + np.array([[0.02, -0.015, 0.01], [-0.01, 0.02, -0.01], [0.015, 0.01, 0.0]])
PRIOR_COV = np.array([0.03 ** 2 * np.eye(3)] * 3)
#: (x, y, yaw) stations of the robot and the landmark it looks at from each.
STATIONS = [((0.0, 0.0, 0.0), 0), ((0.0, 0.0, 0.0), 1), ((0.05, 0.05, 0.3), 2), ((0.05, 0.05, 0.3), 0),
            ((-0.05, 0.0, -0.2), 1), ((-0.05, 0.0, -0.2), 0), ((0.1, 0.1, 0.8), 2), ((0.0, -0.05, 0.0), 1)]
T0_NS = 1_797_000_000_000_000_000
NODE_PARAMS = {"robot_id": ROBOT, "bundle_path": "/nonexistent/bundle", "downsample": 24, "ideal_width": 1280,
               "ideal_height": 1024, "ideal_fov_deg": 60.0, "ideal_baseline_m": 0.12, "mount_height_m": 0.30,
               "max_range_m": 1.0}


class _Landmarks:
    ids, colors, means, covariances = list(IDS), list(COLORS), PRIOR, PRIOR_COV


def patch_bundle(mp):
    """Make ``planner_core.bundle.load_bundle`` return this file's landmarks (whether or not it exists)."""
    bundle = types.SimpleNamespace(landmarks=_Landmarks(), clusters=[])
    try:
        import planner_core.bundle as mod
        mp.setattr(mod, "load_bundle", lambda path: bundle)
    except ImportError:
        mod = types.ModuleType("planner_core.bundle")
        mod.load_bundle = lambda path: bundle
        mp.setitem(sys.modules, "planner_core.bundle", mod)
    return bundle


def _stamp(msg, t_ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
    msg.header.frame_id = "map"


def record_run(run_dir, images=True, observations=True, estimates=True, late_pose=False, swing=None,
               params=None, relative=False, early=0, decisions=True, late_inputs=None, unreceived=None):
    """Drive a real TriangulationKf through the stations; return (bag path, node estimator, counts).

    ``late_pose``: the pose and pan stamped at the capture reach the node before the
    images but the recorder after them (as on a live bag: each topic arrives on its own).
    ``swing``: index of a station where the servo arrives only 100 ms before the capture
    (its readings at -300 and -200 ms are 0.05 rad off the goal).
    ``params``: node parameters over NODE_PARAMS; ``relative``: the params file is written
    as the launcher writes it (paths inside the run relative) and the node runs in the run.
    ``early``: pairs (with their poses) recorded 3 s apart before the node runs (the
    recorder subscribed first): in the bag, never seen by the node.
    ``decisions``: the node's landmarks/pair_decisions are recorded.
    ``late_inputs``: index of a station whose capture-time pose and pan reach the node only
    after it gave up waiting (``input_wait_s`` must then be short, e.g. 0.05 s), while the
    recorder has them in time. ``unreceived``: index of a station whose images the
    recorder has and the node never receives.
    """
    import rclpy
    from dhc_bringup.team import NodeSpec, write_params_file
    from dhc_hardware.vision.colors import default_color_table
    from dhc_hardware.vision.renderer import SyntheticStereoRenderer
    from dhc_hardware.vision.rig import pan_towards
    from dhc_interfaces.msg import LandmarkEstimateArray, StereoObservation
    from dhc_recorder.bag_writer import BagWriter, make_qos
    from dhc_triangulation.triangulation_kf_node import TriangulationKf
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image, JointState

    run_dir.mkdir(parents=True, exist_ok=True)
    pfile = write_params_file(NodeSpec("dhc_triangulation", "triangulation_kf", "triangulation_kf", f"/{ROBOT}",
                                       dict(NODE_PARAMS, **(params or {}))),
                              run_dir / "params" / f"{ROBOT}__triangulation_kf.yaml",
                              run_dir=run_dir if relative else None)
    mp = pytest.MonkeyPatch()
    patch_bundle(mp)
    if relative:
        mp.chdir(run_dir)
    rclpy.init(args=["--ros-args", "-r", f"__ns:=/{ROBOT}", "--params-file", str(pfile)])
    node = None
    try:
        node = TriangulationKf()
        out = []
        node.obs_pub.publish = lambda m: out.append((f"/{ROBOT}/landmarks/observations", m))
        node.est_pub.publish = lambda m: out.append((f"/{ROBOT}/landmarks/estimates", m))
        node.decision_pub.publish = lambda m: out.append((f"/{ROBOT}/landmarks/pair_decisions", m))
        table = default_color_table()
        renderer = SyntheticStereoRenderer(node.camera, list(IDS), [table[c].bgr for c in COLORS], TRUTH, seed=5)
        rng = np.random.default_rng(11)
        writer = BagWriter(run_dir / "bag").open()
        qos = [make_qos(depth=10)]
        topics = {f"/{ROBOT}/mocap/pose": "geometry_msgs/msg/PoseStamped",
                  f"/{ROBOT}/joint_states": "sensor_msgs/msg/JointState",
                  f"/{ROBOT}/stereo/left/image_raw": "sensor_msgs/msg/Image",
                  f"/{ROBOT}/stereo/right/image_raw": "sensor_msgs/msg/Image",
                  f"/{ROBOT}/landmarks/observations": "dhc_interfaces/msg/StereoObservation",
                  f"/{ROBOT}/landmarks/estimates": "dhc_interfaces/msg/LandmarkEstimateArray",
                  f"/{ROBOT}/landmarks/pair_decisions": "dhc_interfaces/msg/PairDecision"}
        keep = {f"/{ROBOT}/landmarks/observations": observations, f"/{ROBOT}/landmarks/estimates": estimates,
                f"/{ROBOT}/landmarks/pair_decisions": decisions}
        for t, typ in topics.items():
            if keep.get(t, images):
                writer.add_topic(t, typ, qos)
        log_ns = [T0_NS]

        def emit(topic, msg):
            log_ns[0] += 1_000_000
            if keep.get(topic, images):
                writer.write(topic, serialize_message(msg), log_ns[0])

        def flush_published():
            while out:
                topic, msg = out.pop(0)
                emit(topic, msg)

        for j in range(early):
            t_cap = T0_NS - (early - j) * 3_000_000_000
            log_ns[0] = t_cap - 400_000_000
            (x, y, yaw), target = STATIONS[0]
            pan = pan_towards(x, y, yaw, TRUTH[target])
            for dt in (-300, -200, -100, 0):
                ps = PoseStamped()
                _stamp(ps, t_cap + dt * 1_000_000)
                ps.pose.position.x, ps.pose.position.y = x, y
                ps.pose.orientation.z, ps.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
                js = JointState()
                _stamp(js, t_cap + dt * 1_000_000)
                js.name, js.position = ["pan_joint"], [pan]
                emit(f"/{ROBOT}/mocap/pose", ps)
                emit(f"/{ROBOT}/joint_states", js)
            for side, img in enumerate(renderer.render(node.estimator.rig_pose((x, y, yaw), pan))):
                m = Image()
                _stamp(m, t_cap)
                m.height, m.width = img.shape[:2]
                m.encoding, m.step = "bgr8", img.shape[1] * 3
                m.data = img.tobytes()
                emit(f"/{ROBOT}/stereo/{('left', 'right')[side]}/image_raw", m)
        log_ns[0] = max(log_ns[0], T0_NS)
        node._publish_estimates()          # the 1 Hz timer before any pair: priors only
        flush_published()
        for k, ((x, y, yaw), target) in enumerate(STATIONS):
            t_cap = T0_NS + (k + 1) * 1_000_000_000
            pan = pan_towards(x, y, yaw, TRUTH[target])
            late = []
            for dt in (-300, -200, -100, 0):       # mocap + servo states up to the capture stamp
                ps = PoseStamped()
                _stamp(ps, t_cap + dt * 1_000_000)
                ps.pose.position.x = x + float(rng.normal(0, 0.001))
                ps.pose.position.y = y + float(rng.normal(0, 0.001))
                my = yaw + float(rng.normal(0, 0.002))
                ps.pose.orientation.z, ps.pose.orientation.w = math.sin(my / 2), math.cos(my / 2)
                js = JointState()
                _stamp(js, t_cap + dt * 1_000_000)
                off = 0.05 if k == swing and dt <= -200 else 0.0
                js.name, js.position = ["pan_joint"], [pan + off + float(rng.normal(0, 0.001))]
                if k == late_inputs and dt == 0:
                    node_late = (ps, js)
                else:
                    node._on_pose(ps)
                    node._on_joints(js)
                if late_pose and dt == 0:
                    late = [(f"/{ROBOT}/mocap/pose", ps), (f"/{ROBOT}/joint_states", js)]
                else:
                    emit(f"/{ROBOT}/mocap/pose", ps)
                    emit(f"/{ROBOT}/joint_states", js)
            left, right = renderer.render(node.estimator.rig_pose((x, y, yaw), pan))
            for side, img in enumerate((left, right)):
                m = Image()
                _stamp(m, t_cap)
                m.height, m.width = img.shape[:2]
                m.encoding, m.step = "bgr8", img.shape[1] * 3
                m.data = img.tobytes()
                emit(f"/{ROBOT}/stereo/{('left', 'right')[side]}/image_raw", m)
                if k != unreceived:
                    node._on_image(side, m)
            if k == late_inputs:                    # the node gives up waiting, then they come
                import time
                time.sleep(float(node.p["input_wait_s"]) + 0.01)
                node._drain()
                node._on_pose(node_late[0])
                node._on_joints(node_late[1])
            for topic, msg in late:
                emit(topic, msg)
            flush_published()
            writer.flush()                          # one MCAP chunk per station
        stats = writer.close()
        return run_dir / "bag", node.estimator, {t: s.written for t, s in stats.items()}
    finally:
        if node is not None:
            node.destroy_node()           # no stale participant for later tests in this domain
        rclpy.shutdown()
        mp.undo()


@pytest.fixture
def run(tmp_path, ros_domain):
    return record_run(tmp_path / "run")


def _node_estimates(estimator):
    return {i: (m, c, n, obs) for i, _, m, c, n, obs in estimator.estimates()}


def test_image_replay_reproduces_the_recorded_estimates(run):
    bag, node_est, counts = run
    res = replay_bag(bag)
    assert res.mode == "images" and res.robot == ROBOT
    assert res.params_source.endswith("params/r1__triangulation_kf.yaml")
    assert res.priors_source.startswith("prior-only")     # the bundle path of the run does not exist
    assert res.pairs == len(STATIONS)
    assert res.fused == counts[f"/{ROBOT}/landmarks/observations"] >= 6
    assert not res.damage and res.decode_errors == 0
    d = res.differences()
    assert d["max_mean_diff_m"] <= 1e-9 and d["max_cov_diff_m2"] <= 1e-9
    assert not d["count_mismatch_ids"] and not d["missing_ids"]
    assert res.matches_recorded(1e-9)
    # real fusing happened: the estimates moved from the priors towards the truth
    for k, lid in enumerate(IDS):
        e = res.estimates[lid]
        assert e["n_observations"] >= 1 and e["observers"] == [ROBOT] * e["n_observations"]
        assert np.linalg.norm(np.subtract(e["mean"], TRUTH[k])) < np.linalg.norm(PRIOR[k] - TRUTH[k])
    # and they are the node's own filters, bit for bit
    for lid, (m, c, n, _) in _node_estimates(node_est).items():
        assert np.array_equal(res.estimates[lid]["mean"], m)
        assert np.array_equal(res.estimates[lid]["covariance"], c.ravel())


def test_poses_recorded_after_the_images(tmp_path, ros_domain):
    """The node had the capture-time pose before the images, the recorder got it after them."""
    bag, _, _ = record_run(tmp_path / "run", late_pose=True)
    res = replay_bag(bag)
    assert res.pairs == len(STATIONS) and res.matches_recorded(1e-9)
    d = res.differences()
    assert d["max_mean_diff_m"] == 0.0 and d["max_cov_diff_m2"] == 0.0
    # only what was recorded before each pair: an older, different noisy pose
    res = replay_bag(bag, pose_lookup="recorded")
    assert res.pairs == len(STATIONS) and res.differences()["max_mean_diff_m"] > 1e-6


def test_pair_imaged_while_the_servo_swings_is_rejected_live_and_in_replay(tmp_path, ros_domain):
    """rig_moving: the node drops the pair of the swinging station, the replay skips it too."""
    bag, _, counts = record_run(tmp_path / "run", swing=1)
    res = replay_bag(bag)
    assert res.skipped == {"rig_moving": 1}
    assert res.pairs == len(STATIONS) - 1
    assert res.matches_recorded(1e-9)
    d = res.differences()
    assert d["max_mean_diff_m"] == 0.0 and d["max_cov_diff_m2"] == 0.0
    _, _, still = record_run(tmp_path / "still")
    assert counts[f"/{ROBOT}/landmarks/observations"] < still[f"/{ROBOT}/landmarks/observations"]


def test_pairs_recorded_before_the_robot_ran_are_named_and_skipped(tmp_path, ros_domain, capsys):
    """The recorder had the cameras before triangulation_kf ran: those pairs never reached
    the robot. Its prior-only estimates, recorded after them, prove it; the replay skips them.
    (A bag without the robot's landmarks/pair_decisions: with them, those pairs have no
    record and are skipped as robot_not_received, test_replay_decisions.)"""
    bag, est, counts = record_run(tmp_path / "run", early=2, decisions=False)
    with_records = replay_bag(record_run(tmp_path / "records", early=2)[0])
    assert with_records.skipped == {"robot_not_received": 2} and with_records.matches_recorded(1e-9)
    res = replay_bag(bag)
    assert res.skipped == {"before_robot_ready": 2}
    assert res.pairs == len(STATIONS) and res.matches_recorded(1e-9) and not res.pair_differences
    assert replay_cli.main([str(bag)]) == 0
    # without the rule they would be fused: the difference is named, pair by pair
    from dhc_replay import engine
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(engine, "robot_ready_ns", lambda *a, **k: None)
        res = replay_bag(bag)
        assert not res.matches_recorded(1e-9)
        assert len(res.pair_differences) == 2
        for d in res.pair_differences:
            assert d["recorded"] == [] and d["replayed"]
            assert "before the robot's first landmarks/estimates" in d["reason"]
        assert replay_cli.main([str(bag)]) == 1
    out = capsys.readouterr().out
    assert out.count("its triangulation_kf was not running yet") == 2


def test_observations_only_replay_of_a_full_bag(run):
    bag, _, counts = run
    res = replay_bag(bag, observations_only=True)
    assert res.mode == "observations" and res.pairs == 0
    assert res.fused == counts[f"/{ROBOT}/landmarks/observations"]
    assert res.matches_recorded(1e-9)


def test_bag_with_only_observations_and_estimates(tmp_path, ros_domain):
    bag, _, counts = record_run(tmp_path / "run", images=False)
    assert f"/{ROBOT}/stereo/left/image_raw" not in counts
    res = replay_bag(bag)
    assert res.mode == "observations"
    assert res.matches_recorded(1e-9)
    assert res.observations_per_s > 0


def test_cli_prints_estimates_and_json(run, capsys):
    bag, _, _ = run
    assert replay_cli.main([str(bag)]) == 0
    text = capsys.readouterr().out
    assert "reproduced the last recorded estimates" in text and "observations/s" in text
    assert replay_cli.main([str(bag), "--json", "--robot", ROBOT, "--observations-only"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["matches_recorded_1e-9"] and doc["mode"] == "observations"
    assert [e["id"] for e in doc["estimates"]] == list(IDS)


def test_parameter_override_changes_the_replay(run, capsys):
    bag, _, _ = run
    # a tighter range limit rejects observations the robot accepted: replay differs, exit 1
    res = replay_bag(bag, overrides={"max_range_m": 0.3})
    assert res.rejected.get("max_range", 0) > 0 and not res.matches_recorded()
    assert replay_cli.main([str(bag), "-p", "max_range_m=0.3"]) == 1
    assert "DIFFERENT" in capsys.readouterr().out


def test_truncated_bag_is_read_up_to_the_damage(run, capsys):
    bag, _, _ = run
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    intact = [(m.topic, m.data) for m in BagReader(bag).messages()]
    cut = len(data) // 2
    mcap.write_bytes(data[:cut])
    reader = BagReader(bag)
    got = [(m.topic, m.data) for m in reader.messages()]
    assert got == intact[:len(got)] and len(got) < len(intact)
    kinds = [d.kind for d in reader.damage]
    assert "truncated" in kinds or "no_footer" in kinds
    assert "missing_messages" in kinds            # metadata.yaml says how many there were
    trunc = next(d for d in reader.damage if d.kind in ("truncated", "no_footer"))
    assert trunc.file == str(mcap) and 0 < trunc.offset <= cut and trunc.messages_read == len(got)
    assert replay_cli.main([str(bag), "--observations-only"]) == 1
    out = capsys.readouterr().out
    assert "DAMAGE truncated" in out or "DAMAGE no_footer" in out
    assert str(mcap) in out


def test_corrupted_chunk_and_missing_metadata(run, capsys):
    bag, _, _ = run
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    intact = list(BagReader(bag).messages())
    chunks = sorted({m.offset for m in intact})
    assert len(chunks) >= 4
    third = chunks[2]
    before = sum(1 for m in intact if m.offset < third)
    in_third = sum(1 for m in intact if m.offset == third)
    # first record inside the third chunk (uncompressed): header 9 + 8 + 8 + 8 + 4 + 4 + 8 bytes
    data[third + 49 + 1: third + 49 + 9] = (2 ** 40).to_bytes(8, "little")
    mcap.write_bytes(bytes(data))
    (bag / "metadata.yaml").unlink()            # as if the recorder was killed
    reader = BagReader(bag)
    got = list(reader.messages())
    assert len(got) == len(intact) - in_third            # only that chunk is lost
    assert [m.data for m in got[:before]] == [m.data for m in intact[:before]]
    kinds = {d.kind: d for d in reader.damage}
    assert "metadata" in kinds and kinds["bad_chunk"].offset == third
    assert kinds["bad_chunk"].messages_read == before
    assert replay_cli.main([str(bag), "--observations-only"]) == 1
    out = capsys.readouterr().out
    assert f"DAMAGE bad_chunk: {mcap} at byte {third}" in out
    # the top-level framing broken (length of the fourth chunk): reading stops there
    fourth = chunks[3]
    data[fourth + 1: fourth + 9] = (2 ** 40).to_bytes(8, "little")
    mcap.write_bytes(bytes(data))
    reader = BagReader(bag)
    got = list(reader.messages())
    assert len(got) == sum(1 for m in intact if m.offset < fourth) - in_third
    trunc = [d for d in reader.damage if d.kind == "truncated"]
    assert trunc and trunc[0].offset == fourth and "runs past the end" in trunc[0].detail


def test_bad_inputs_are_rejected_with_a_reason(tmp_path, run, capsys):
    bag, _, _ = run
    assert replay_cli.main([str(tmp_path / "nope")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert replay_cli.main([str(bag), "--robot", "r9"]) == 2
    err = capsys.readouterr().err
    assert "robot r9: none of its inputs are in the bag" in err and "/r9/stereo/left/image_raw" in err
    assert "default names: ['/r1']" in err
    assert replay_cli.main([str(bag), "-p", "no_such_param=1"]) == 2
    assert replay_cli.main([str(bag), "-p", "garbage"]) == 2
    not_mcap = tmp_path / "garbage.mcap"
    not_mcap.write_bytes(b"this is not an mcap file at all")
    assert replay_cli.main([str(not_mcap)]) == 2          # nothing of any robot to replay
    assert "no robot" in capsys.readouterr().err
    with pytest.raises(HardwareConfigError, match="pose_lookup"):
        replay_bag(bag, pose_lookup="arrival")
    with pytest.raises(HardwareConfigError, match="rate"):
        replay_bag(bag, rate="2x")


def test_missing_priors_are_reported(tmp_path, ros_domain, capsys):
    bag, _, _ = record_run(tmp_path / "run", estimates=False)
    assert replay_cli.main([str(bag)]) == 2
    assert "give --bundle" in capsys.readouterr().err


def test_explicit_bundle_gives_the_priors(run):
    bag, _, _ = run
    with pytest.MonkeyPatch.context() as mp:
        patch_bundle(mp)
        res = replay_bag(bag, bundle="some/bundle")
    assert res.priors_source == "bundle some/bundle"
    assert res.matches_recorded(1e-9)


def test_replay_needs_no_rclpy(run, run_python):
    bag, _, _ = run
    code = f"""
import sys
from dhc_replay.replay import main
code = main([{str(bag)!r}, "--json"])
bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')
             or m.split('.')[0].endswith('_msgs') or m.split('.')[0] == 'dhc_interfaces')
print("EXIT", code, "ROS", ",".join(bad))
"""
    out = run_python(code, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1].split() == ["EXIT", "0", "ROS"]


def test_recorded_rate_paces_by_the_log_times(run):
    bag, _, _ = run
    asked = []
    # a clock that stands still: the pace asked for does not depend on how fast this machine fuses
    res = replay_bag(bag, rate="recorded", observations_only=True, sleep=asked.append, clock=lambda: 0.0)
    times = [m.log_time_ns for m in BagReader(bag).messages(topics={f"/{ROBOT}/landmarks/observations"})]
    span = (times[-1] - times[0]) * 1e-9
    assert res.matches_recorded(1e-9) and len(asked) == len(times) - 1
    assert max(asked) == pytest.approx(span, abs=0.5)     # the sleeps do not pass time here
    assert asked == sorted(asked)
