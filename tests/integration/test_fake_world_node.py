"""The fake world's truth for the fake cameras, over real DDS: nothing is streamed, and a
request on ``fake/truth_request`` is answered with the world's own samples that bracket the
requested exposure instant, the true (noise-free) pose and pan angle."""
import math

import pytest

from rosutil import spin_until

START = (0.5, -0.3, 1.0)        # x m, y m, yaw rad of r1
RATE_HZ = 50.0


@pytest.fixture(scope="module")
def lab_bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    out = tmp_path_factory.mktemp("bundle") / "lab"
    build_bundle(load_scenario("vii-lab"), out, workers=1, progress=False)
    return out


@pytest.fixture
def world(ros, start_node, tmp_path, lab_bundle):
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    from dhc_ros_util import RELIABLE, SENSOR_STREAM
    proc = start_node("dhc_fake_world", "fake_world", "/", {
        "bundle_path": str(lab_bundle), "robot_names": "[r1]", "start_poses": f"[{START[0]}, {START[1]}, {START[2]}]",
        "device_dir": str(tmp_path / "dev"), "mocap_rate_hz": RATE_HZ}, tmp_path)
    got = {"mocap": [], "base": [], "pan": []}
    ros.create_subscription(PoseStamped, "/r1/mocap/pose", got["mocap"].append, SENSOR_STREAM)
    ros.create_subscription(PoseStamped, "/r1/fake/base_truth", got["base"].append, RELIABLE)
    ros.create_subscription(JointState, "/r1/fake/pan_truth", got["pan"].append, RELIABLE)
    request = ros.create_publisher(Header, "/r1/fake/truth_request", RELIABLE)
    assert spin_until(ros, lambda: len(got["mocap"]) >= 10 and request.get_subscription_count() > 0, 60), proc.log()
    return got, request, proc


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _ask(ros, request, t_ns):
    from std_msgs.msg import Header
    msg = Header()
    msg.stamp.sec, msg.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
    request.publish(msg)


def test_no_truth_is_streamed_without_a_request(ros, world):
    got, _, _ = world
    n = len(got["mocap"])
    spin_until(ros, lambda: len(got["mocap"]) >= n + 50, 10)      # a second of mocap
    assert len(got["mocap"]) >= n + 50
    assert got["base"] == [] and got["pan"] == []


def test_a_past_instant_is_answered_with_the_two_ticks_that_bracket_it(ros, world):
    got, request, _ = world
    stamps = [_ns(m.header.stamp) for m in got["mocap"]]
    t = (stamps[-3] + stamps[-2]) // 2            # between two ticks the world has already made
    _ask(ros, request, t)
    assert spin_until(ros, lambda: len(got["base"]) >= 2 and len(got["pan"]) >= 2, 10)
    spin_until(ros, lambda: False, 0.3)
    base = [_ns(m.header.stamp) for m in got["base"]]
    assert base == [stamps[-3], stamps[-2]]        # exactly the ticks before and after t
    assert [_ns(m.header.stamp) for m in got["pan"]] == base
    for m in got["base"]:                           # the truth: no mocap noise
        q = m.pose.orientation
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        assert (m.pose.position.x, m.pose.position.y) == pytest.approx(START[:2], abs=1e-12)
        assert yaw == pytest.approx(START[2], abs=1e-12)
    assert all(m.name == ["pan_joint"] and m.position[0] == pytest.approx(0.0, abs=1e-9) for m in got["pan"])
    mocap = [m for m in got["mocap"] if _ns(m.header.stamp) in base]
    assert mocap and all(abs(m.pose.position.x - START[0]) > 0 for m in mocap)   # the mocap is noisy


def test_a_future_instant_is_answered_by_the_first_tick_at_or_after_it(ros, world):
    got, request, _ = world
    now = ros.get_clock().now().nanoseconds
    t = now + 300_000_000                          # 0.3 s ahead
    _ask(ros, request, t)
    assert spin_until(ros, lambda: len(got["base"]) >= 2, 10)
    first = _ns(got["base"][0].header.stamp)
    assert ros.get_clock().now().nanoseconds >= t  # nothing is answered before the instant
    second = _ns(got["base"][1].header.stamp)
    spin_until(ros, lambda: False, 0.3)
    ticks = sorted(_ns(m.header.stamp) for m in got["mocap"])
    assert second == min(s for s in ticks if s >= t)     # the first tick at or after it
    assert first == max(s for s in ticks if s < t)
    assert len(got["base"]) == 2 and len(got["pan"]) == 2    # and nothing more
