"""dhc_navigation.sightings: the latest sighting per landmark and the pan goal."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dhc_navigation.sightings import SightingMemory, pan_goal


def test_a_sighting_is_used_only_for_images_of_the_current_attempt_and_while_fresh():
    mem = SightingMemory(max_age_s=10.0)
    assert mem.since(3, 0.0, 1.0) is None
    assert mem.add(3, 100.0, (0.5, 0.1, 0.2), "border")
    point, reason = mem.since(3, 99.5, 101.0)
    np.testing.assert_array_equal(point, [0.5, 0.1, 0.2])
    assert reason == "border"
    assert mem.since(3, 100.5, 101.0) is None        # seen before this attempt's first capture
    assert mem.since(3, 99.0, 110.5) is None         # 10.5 s old
    assert mem.since(4, 0.0, 101.0) is None          # another landmark
    point[0] = 9.0                                   # callers get a copy
    assert mem.since(3, 99.5, 101.0)[0][0] == 0.5


def test_older_and_non_finite_sightings_are_dropped():
    mem = SightingMemory()
    assert mem.add(1, 50.0, (1.0, 2.0, 0.2))
    assert not mem.add(1, 49.0, (5.0, 5.0, 0.2))     # delivered late: the newer one stays
    assert not mem.add(1, 51.0, (math.nan, 2.0, 0.2))
    assert not mem.add(1, math.inf, (1.0, 2.0, 0.2))
    assert not mem.add(1, 52.0, (1.0, 2.0))          # not 3-D
    np.testing.assert_array_equal(mem.since(1, 0.0, 55.0)[0], [1.0, 2.0, 0.2])
    assert mem.add(1, 53.0, (1.5, 2.0, 0.2))
    np.testing.assert_array_equal(mem.since(1, 0.0, 55.0)[0], [1.5, 2.0, 0.2])


@pytest.mark.parametrize("pose,forward,target,want", [
    ((0.0, 0.0, 0.0), 0.0, (1.0, 0.0), 0.0),
    ((0.0, 0.0, 0.0), 0.0, (0.0, 1.0), math.pi / 2),
    ((0.0, 0.0, math.pi / 2), 0.0, (1.0, 0.0), -math.pi / 2),
    ((1.0, 1.0, math.pi), 0.0, (0.0, 1.0, 0.3), 0.0),
    ((0.0, 0.0, 0.0), 0.5, (0.5, 1.0), math.pi / 2),   # the pan axis is 0.5 m ahead
])
def test_pan_goal(pose, forward, target, want):
    assert pan_goal(pose, forward, target) == pytest.approx(want)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), yaw=st.floats(-10, 10), tx=st.floats(-5, 5), ty=st.floats(-5, 5))
def test_pan_goal_points_the_rig_at_the_target(x, y, yaw, tx, ty):
    if math.hypot(tx - x, ty - y) < 1e-3:
        return
    a = pan_goal((x, y, yaw), 0.0, (tx, ty))
    assert -math.pi <= a <= math.pi
    heading = yaw + a
    assert math.cos(heading) * (tx - x) + math.sin(heading) * (ty - y) == pytest.approx(math.hypot(tx - x, ty - y))
