"""dhc_navigation.path_planner: shortest paths around disc obstacles (visibility graph)."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from dhc_navigation.path_planner import plan_path, segment_clear


def polyline(start, path):
    return np.vstack([np.asarray(start, float)[None], path])


def length(points):
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def test_clear_segment_is_returned_as_is():
    out = plan_path([0, 0], [2, 0], [[1.0, 1.0, 0.03]], 0.2)
    np.testing.assert_allclose(out, [[2.0, 0.0]])


def test_one_ball_on_the_line_is_bypassed_with_clearance_and_near_optimal_length():
    obs = [[1.0, 0.0, 0.03]]
    out = plan_path([0, 0], [2, 0], obs, 0.22)
    pts = polyline([0, 0], out)
    assert len(out) >= 2 and np.allclose(out[-1], [2, 0])
    assert all(segment_clear(a, b, obs, 0.22 - 1e-6) for a, b in zip(pts[:-1], pts[1:]))
    # the exact shortest path around a disc of radius R = 0.25: 2 tangents + the arc between
    R = 0.25
    tangent = math.sqrt(1.0 - R * R)
    exact = 2 * tangent + R * (math.pi - 2 * math.acos(R / 1.0))
    assert exact <= length(pts) <= exact * 1.05


def test_obstacle_at_the_goal_or_start_is_ignored():
    out = plan_path([0, 0], [1, 0], [[1.0, 0.05, 0.03], [0.0, -0.05, 0.03]], 0.22)
    np.testing.assert_allclose(out, [[1.0, 0.0]])


def test_walled_in_goal_gives_the_straight_segment():
    ring = [[2 + 0.3 * math.cos(a), 0.3 * math.sin(a), 0.05] for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
    out = plan_path([0, 0], [2, 0], ring, 0.2)
    np.testing.assert_allclose(out, [[2.0, 0.0]])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), min_size=1, max_size=10),
       st.tuples(st.floats(-2, 2), st.floats(-2, 2)), st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
def test_every_planned_segment_keeps_the_clearance(centres, start, goal):
    clearance = 0.2
    obs = np.array([[x, y, 0.03] for x, y in centres])
    out = plan_path(start, goal, obs, clearance)
    assert np.allclose(out[-1], goal)
    reach = obs[:, 2] + clearance
    keep = (np.linalg.norm(obs[:, :2] - start, axis=1) > reach) & (np.linalg.norm(obs[:, :2] - goal, axis=1) > reach)
    pts = polyline(start, out)
    if len(out) > 1 or segment_clear(start, goal, obs[keep], clearance):
        for a, b in zip(pts[:-1], pts[1:]):
            assert segment_clear(a, b, obs[keep], clearance - 1e-6)
