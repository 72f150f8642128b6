"""planner_core.layout: workspaces inside the room and clear of every ball, starts clear."""
import copy

import numpy as np
import pytest

from planner_core.errors import PlannerConfigError
from planner_core.layout import LayoutSpec, layout_problems, points_in_polygon, workspace_positions
from planner_core.scenario import load_scenario


def lab_doc():
    return copy.deepcopy(load_scenario("vii-lab").document)


def test_points_in_polygon_inside_outside_and_on_edges():
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    pts = [[0.5, 0.5], [1.5, 0.5], [0.0, 0.5], [1.0, 1.0], [-1e-12, 0.2], [0.5, -0.01]]
    np.testing.assert_array_equal(points_in_polygon(pts, square), [True, False, True, True, True, False])
    concave = [[0, 0], [2, 0], [2, 2], [1, 1], [0, 2]]           # notch at the top
    np.testing.assert_array_equal(points_in_polygon([[1, 1.5], [0.5, 1.0], [1.5, 0.5]], concave),
                                  [False, True, True])


def test_shipped_lab_layout_is_valid_and_declared():
    s = load_scenario("vii-lab")
    assert (s.layout.room, s.layout.clearance, s.layout.robot_radius) == ("lab square", 0.30, 0.17)
    assert layout_problems(s) == []
    spaces = workspace_positions(s)
    assert len(spaces) == 8 and all(p.shape[1] == 2 for p in spaces)


def test_a_ball_moved_next_to_a_workspace_names_the_offending_landmark():
    doc = lab_doc()
    doc["landmarks"][5]["mean"] = [-0.45, 0.0, 0.2]   # purple: 0.05 m from red's circle ring (r 0.30-0.50)
    with pytest.raises(PlannerConfigError) as exc:
        load_scenario(doc)
    assert exc.value.field.startswith("landmarks[")
    assert "landmark 5" in str(exc.value) and "clearance 0.3 m" in str(exc.value)


def test_a_workspace_outside_the_room_is_refused():
    doc = lab_doc()
    doc["landmarks"][0]["mean"] = [0.8, 0.0, 0.2]     # red's full circle (r 0.5) crosses x = 1.1
    doc["landmarks"][6]["mean"] = [1.05, 0.9, 0.2]    # keep magenta out of the way
    doc["layout"] = {"clearance": 0.0, "robot_radius": 0.0}        # load it, then check with the lab's rules
    problems = layout_problems(load_scenario(doc), spec=LayoutSpec(room="lab square", clearance=0.30))
    assert "landmarks[0]" in [f for f, _ in problems]
    assert any("outside the room 'lab square'" in m for f, m in problems if f == "landmarks[0]")


def test_starts_too_close_to_a_ball_or_to_each_other():
    s = load_scenario("vii-lab")
    ok = [[-0.35, 0.95], [0.35, 0.95]]
    assert layout_problems(s, starts=ok, start_field="robots") == []
    near_ball = layout_problems(s, starts=[[0.1, 0.1], [0.35, 0.95]], start_field="robots")
    assert near_ball[0][0] == "robots[0]" and "from landmark 0" in near_ball[0][1]
    crowded = layout_problems(s, starts=[[-0.35, 0.95], [-0.2, 0.95]], start_field="robots")
    assert crowded == [("robots[1]", crowded[0][1])] and "from the start of robot 0" in crowded[0][1]
    outside = layout_problems(s, starts=[[0.0, 1.5]], start_field="robots")
    assert outside[0][0] == "robots[0]" and "outside the room" in outside[0][1]


def test_layout_room_must_be_a_closed_outline():
    doc = lab_doc()
    doc["layout"]["room"] = "no such outline"
    with pytest.raises(PlannerConfigError) as exc:
        load_scenario(doc)
    assert exc.value.field == "layout.room"
    doc["layout"] = {"clearance": -1}
    with pytest.raises(PlannerConfigError) as exc:
        load_scenario(doc)
    assert exc.value.field == "layout.clearance"


def test_shells_and_baseline_scenarios_have_no_physical_layout():
    for name in ("vi-a-single", "vi-b-queens", "vi-c-team"):
        assert layout_problems(load_scenario(name)) == []
