"""triangulation_kf over DDS: a good pair is fused; zero disparity and malformed images are
rejected with a logged reason and the node keeps running; a ball seen by one camera only
is published as a sighting where it is."""
import math
import time

import numpy as np
import pytest

from rosutil import NodeProcess, publish_rig_state, publish_stereo_pair, spin_until


@pytest.fixture(scope="module")
def lab_bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    out = tmp_path_factory.mktemp("bundle") / "lab"
    build_bundle(load_scenario("vii-lab"), out, workers=1, progress=False)
    return out


def test_good_pair_fused_bad_pairs_rejected(ros_domain, tmp_path, lab_bundle):
    import rclpy
    from dhc_hardware.factory import stereo_calibration
    from dhc_hardware.vision.colors import default_color_table
    from dhc_hardware.vision.renderer import SyntheticStereoRenderer
    from dhc_hardware.vision.rig import RigMount, RigPose
    from dhc_interfaces.msg import LandmarkEstimateArray, LandmarkSighting, PairDecision, StereoObservation
    from geometry_msgs.msg import PoseStamped
    from planner_core.bundle import load_bundle
    from sensor_msgs.msg import Image, JointState

    params = dict(bundle_path=str(lab_bundle), robot_id="r1", ideal_fov_deg=54.18, mount_tilt_rad=0.2)
    node_proc = NodeProcess("dhc_triangulation", "triangulation_kf", "/r1", params, tmp_path)
    rclpy.init()
    node = rclpy.create_node("tri_test")
    try:
        lm = load_bundle(lab_bundle).landmarks
        red = np.asarray(lm.means[list(lm.colors).index("red")])
        cam = stereo_calibration(dict(downsample=24, ideal_fov_deg=54.18, ideal_baseline_m=0.12)).rectified_camera()
        table = default_color_table()
        renderer = SyntheticStereoRenderer(cam, [0], [table["red"].bgr], [red], seed=3)
        x, y, yaw = red[0] - 0.4, red[1], 0.0
        rig = RigPose.from_robot(x, y, yaw, 0.0, RigMount(height=0.30, tilt=0.2))
        left, right = renderer.render(rig)
        est, obs = [], []
        node.create_subscription(LandmarkEstimateArray, "/r1/landmarks/estimates", est.append, 10)
        node.create_subscription(StereoObservation, "/r1/landmarks/observations", obs.append, 10)
        decisions = []
        node.create_subscription(PairDecision, "/r1/landmarks/pair_decisions", decisions.append, 50)
        pose_pub = node.create_publisher(PoseStamped, "/r1/mocap/pose", 10)
        js_pub = node.create_publisher(JointState, "/r1/joint_states", 10)
        img_pubs = [node.create_publisher(Image, f"/r1/stereo/{s}/image_raw", 5) for s in ("left", "right")]
        assert spin_until(node, lambda: len(est) > 0, 90), node_proc.log()   # start-up (scipy import) under load

        def publish_state():
            publish_rig_state(node, pose_pub, js_pub, x, y)

        def publish_pair(a, b):
            publish_stereo_pair(node, img_pubs, a, b)

        for _ in range(10):
            publish_state()
            spin_until(node, lambda: False, 0.05)
        def stream_until(predicate, timeout_s):
            """Keep the rig state streaming (as mocap and the servo do) until ``predicate()``."""
            def tick():
                publish_state()
                return predicate()
            return spin_until(node, tick, timeout_s, step_s=0.05)

        publish_pair(left, left)                      # identical images: zero disparity
        publish_pair(left[:10], right[:10])           # wrong size for the calibration
        assert stream_until(lambda: "rejected (disparity)" in node_proc.log()
                            and "rejected (bad_image)" in node_proc.log(), 20), node_proc.log()
        assert obs == [] and node_proc.alive()
        publish_state()
        publish_pair(left, right)
        assert stream_until(lambda: len(obs) == 1, 20), node_proc.log()
        o = obs[0]
        assert o.color == "red" and o.robot_id == "r1"
        assert math.dist((o.point.x, o.point.y, o.point.z), red) < 0.01
        assert np.all(np.linalg.eigvalsh(np.array(o.covariance).reshape(3, 3)) > 0)
        assert spin_until(node, lambda: any(e.color == "red" and e.n_observations == 1
                                            for e in est[-1].estimates), 5)
        # one decision record per pair, in order: zero disparity (processed, nothing fused),
        # wrong size (bad_image), the good pair (processed, red fused)
        assert spin_until(node, lambda: len(decisions) >= 3, 5)
        red_id = int(lm.ids[list(lm.colors).index("red")])
        assert [(d.sequence, d.outcome, list(d.fused_landmark_ids)) for d in decisions[:3]] == \
            [(0, "processed", []), (1, "bad_image", []), (2, "processed", [red_id])]
        assert (decisions[2].header.stamp.sec, decisions[2].header.stamp.nanosec) == \
            (o.header.stamp.sec, o.header.stamp.nanosec)
        assert all(d.robot_id == "r1" and d.header.frame_id == "map" and 0.0 <= d.wait_s < 20.0 for d in decisions)
        # red 0.17 m to the left of where the rig points (23 deg at 0.4 m): out of the left
        # image, in the right one: not measured, but sighted within 0.05 rad of its bearing
        sightings = []
        node.create_subscription(LandmarkSighting, "/r1/landmarks/sightings", sightings.append, 10)
        aside = red + np.array([0.0, 0.17, 0.0])
        left2, right2 = SyntheticStereoRenderer(cam, [0], [table["red"].bgr], [aside], seed=4).render(rig)
        stamps = []

        def sighted():                                # a pair per second until one is matched
            if not stamps or time.monotonic() - stamps[-1][0] > 1.0:
                publish_state()
                stamps.append((time.monotonic(), publish_stereo_pair(node, img_pubs, left2, right2)))
            return any(m.color == "red" for m in sightings)
        assert stream_until(sighted, 30), node_proc.log()
        m = next(m for m in sightings if m.color == "red")
        assert (m.robot_id, m.header.frame_id) == ("r1", "map") and m.reason in ("missing", "too_small", "border")
        assert (m.header.stamp.sec, m.header.stamp.nanosec) in [(t.sec, t.nanosec) for _, t in stamps]
        assert m.landmark_id == int(lm.ids[list(lm.colors).index("red")])
        bearing = math.atan2(m.point.y - y, m.point.x - x)
        assert abs(bearing - math.atan2(aside[1] - y, aside[0] - x)) < 0.05, (m.point, aside)
        assert len(obs) == 1                          # never fused
    finally:
        node.destroy_node()
        rclpy.shutdown()
        code = node_proc.stop()
    assert code == 0
