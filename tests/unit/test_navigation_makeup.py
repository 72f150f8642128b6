"""dhc_navigation.makeup: the make-up view of a landmark whose planned views all failed."""
import numpy as np
import pytest

from dhc_navigation.makeup import makeup_waypoint, planned_view_ranges

#: A semicircle of views (0.4 m) around landmark 3 at (0, 0), and one view of landmark 2 at
#: (0.8, 0) from waypoint 1 (0.4 m off it); waypoint 0 is the entry (no view).
WAYPOINTS = np.array([[0.0, -0.6], [0.4, 0.0], [-0.4, 0.0], [0.0, -0.4], [0.28, -0.28], [-0.28, -0.28]])
OBSERVE = np.array([False, True, True, True, True, True])
TARGETS = np.array([-1, 2, 3, 3, 3, 3])
POSITIONS = {2: (0.8, 0.0, 0.2), 3: (0.0, 0.0, 0.2)}


def test_planned_view_ranges():
    r = planned_view_ranges(WAYPOINTS, OBSERVE, TARGETS, POSITIONS)
    np.testing.assert_allclose(r, [0.4, 0.4, 0.4, 0.396, 0.396], atol=1e-3)
    assert planned_view_ranges(WAYPOINTS, OBSERVE, TARGETS, {3: (0.0, 0.0)}).size == 4   # 2 has no position


def test_a_landmark_seen_once_and_failed_gets_another_waypoint_at_a_planned_range():
    r = planned_view_ranges(WAYPOINTS, OBSERVE, TARGETS, POSITIONS)
    # landmark 2 failed at waypoint 1; waypoint 4 (0.56 m off it) is out of [0.356, 0.44] m,
    # waypoint 0 is 1.0 m off: no other waypoint views it at a planned range
    assert makeup_waypoint(WAYPOINTS, POSITIONS[2], r, {1}, (0.0, 0.0)) is None
    # landmark 3 failed at 2 and 3: the nearest remaining of 1, 4, 5 to the robot at (0.3, -0.3)
    assert makeup_waypoint(WAYPOINTS, POSITIONS[3], r, {2, 3}, (0.3, -0.3)) == 4
    assert makeup_waypoint(WAYPOINTS, POSITIONS[3], r, {2, 3, 4}, (0.3, -0.3)) == 1
    assert makeup_waypoint(WAYPOINTS, POSITIONS[3], r, {1, 2, 3, 4, 5}, (0.3, -0.3)) is None


def test_the_range_window_is_widened_by_the_slack():
    r = np.array([0.4])
    wp = np.array([[0.45, 0.0]])
    assert makeup_waypoint(wp, (0.0, 0.0), r, set(), (0.0, 0.0), slack=0.1) is None
    assert makeup_waypoint(wp, (0.0, 0.0), r, set(), (0.0, 0.0), slack=0.2) == 0


def test_no_planned_views_no_makeup():
    assert makeup_waypoint(WAYPOINTS, (0.0, 0.0), np.zeros(0), set(), (0.0, 0.0)) is None


@pytest.mark.parametrize("failed", [set(), {1}, {1, 2, 3, 4, 5}])
def test_a_failed_waypoint_is_never_chosen(failed):
    r = planned_view_ranges(WAYPOINTS, OBSERVE, TARGETS, POSITIONS)
    k = makeup_waypoint(WAYPOINTS, POSITIONS[3], r, failed, (0.0, -0.6))
    assert k is None or k not in failed
