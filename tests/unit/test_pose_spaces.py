"""planner_core.pose_spaces: §VI-A hemispherical shells, §VII polar grids, hull boundaries."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull

from planner_core.errors import PlannerConfigError
from planner_core.pose_spaces import PoseSpace, hemispherical_shells, hull_boundary, polar_grid, shell_counts

CENTER = np.array([3.0, -2.0, 1.5])


@pytest.fixture(scope="module")
def shells():
    return hemispherical_shells(CENTER)


def test_shell_counts_proportional_to_area():
    counts = shell_counts(177, np.linspace(20, 40, 6))
    # 177 r^2 / sum r^2 = 12.46, 17.95, 24.43, 31.91, 40.39, 49.86 -> largest remainders
    assert counts.tolist() == [13, 18, 24, 32, 40, 50]
    assert shell_counts(10, [1.0, 1.0, 1.0]).sum() == 10
    assert shell_counts(3, [1.0, 100.0, 1000.0]).tolist() == [1, 1, 1]


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 400), st.lists(st.floats(0.5, 50.0), min_size=1, max_size=8))
def test_shell_counts_sum_and_quota(n, radii):
    counts = shell_counts(n, radii)
    assert counts.sum() == n
    quota = n * np.asarray(radii) ** 2 / np.sum(np.asarray(radii) ** 2)
    if n < len(radii):                  # plain largest-remainder rounding
        assert np.all(np.abs(counts - quota) < 1.0 + 1e-9)
    else:                               # and every shell gets a view
        assert counts.min() >= 1


def test_hemispherical_shells_paper_layout(shells):
    ps = shells
    assert ps.size == 177 and ps.d == 3 and ps.kind == "hemispherical_shells"
    np.testing.assert_array_equal(ps.center, CENTER)
    rel = ps.positions - CENTER
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), ps.radii, rtol=1e-12)
    radii, counts = np.unique(ps.radii, return_counts=True)
    np.testing.assert_allclose(radii, [20, 24, 28, 32, 36, 40])
    assert counts.tolist() == [13, 18, 24, 32, 40, 50]
    assert np.all(rel[:, 2] > 0)                           # upper hemisphere
    d = ps.distances()
    assert np.min(d + np.eye(177) * 1e9) > 1.0             # all views distinct
    # Fibonacci spiral: heights uniform in (0, r) on each shell
    outer = rel[ps.radii == 40]
    np.testing.assert_allclose(np.sort(outer[:, 2]), 40 * (np.arange(50) + 0.5) / 50)


def test_hemispherical_shells_are_deterministic(shells):
    again = hemispherical_shells(CENTER)
    np.testing.assert_array_equal(again.positions, shells.positions)
    other = hemispherical_shells(CENTER, seed=1)
    assert not np.allclose(other.positions, shells.positions)
    np.testing.assert_allclose(other.radii, shells.radii)


def test_shell_boundary_is_the_hull(shells):
    ps = shells
    hull = ConvexHull(ps.positions)
    assert set(hull.vertices) <= set(ps.boundary.tolist())
    # the whole outer shell is on the hull, interior shells mostly not
    outer = np.nonzero(ps.radii == 40)[0]
    assert set(outer.tolist()) <= set(ps.boundary.tolist())
    assert len(ps.boundary) < 0.5 * ps.size
    # every boundary point lies on a facet
    dist = ps.positions[ps.boundary] @ hull.equations[:, :3].T + hull.equations[:, 3]
    assert np.all(np.min(np.abs(dist), axis=1) < 1e-6)


@pytest.mark.parametrize("kind,n,n_boundary", [("section", 7 * 5, 7 + 2 * 4),
                                               ("semicircle", 13 * 5, 13 + 2 * 4),
                                               ("circle", 24 * 5, 24)])
def test_polar_grids_of_section_vii(kind, n, n_boundary):
    c = np.array([1.0, 2.0])
    g = polar_grid(c, 0.30, 0.50, 5, 15.0, kind=kind, heading_deg=30.0, camera_height=0.25)
    assert g.size == n and g.d == 2 and g.kind == kind
    rel = g.positions - c
    r = np.linalg.norm(rel, axis=1)
    np.testing.assert_allclose(np.unique(np.round(r, 12)), [0.30, 0.35, 0.40, 0.45, 0.50])
    ang = np.rad2deg(np.arctan2(rel[:, 1], rel[:, 0])) - 30.0
    np.testing.assert_allclose(np.mod(ang + 1e-9, 15.0), 0.0, atol=1e-6)
    assert len(g.boundary) == n_boundary
    assert np.all(r[g.boundary] > 0.3 - 1e-12)
    # all poses of the outer ring are entry points
    assert set(np.nonzero(np.isclose(r, 0.5))[0]) <= set(g.boundary.tolist())
    cams = g.camera_positions()
    assert cams.shape == (n, 3) and np.all(cams[:, 2] == 0.25)


def test_section_opening_and_heading():
    g = polar_grid(np.zeros(2), 1.0, 1.0, 1, 15.0, kind="section", heading_deg=90.0, section_deg=60.0)
    ang = np.sort(np.rad2deg(np.arctan2(g.positions[:, 1], g.positions[:, 0])))
    np.testing.assert_allclose(ang, [60, 75, 90, 105, 120])


def test_translated(shells):
    off = np.array([10.0, 0.0, -1.0])
    t = shells.translated(off)
    np.testing.assert_allclose(t.positions, shells.positions + off)
    np.testing.assert_allclose(t.center, CENTER + off)
    np.testing.assert_array_equal(t.boundary, shells.boundary)
    np.testing.assert_allclose(t.radii, shells.radii)
    with pytest.raises(PlannerConfigError):
        shells.translated([1.0, 2.0])


def test_pose_space_arrays_are_read_only(shells):
    with pytest.raises(ValueError):
        shells.positions[0, 0] = 1.0


def test_hull_boundary_degenerate_sets():
    assert hull_boundary(np.array([[0.0, 0.0], [1.0, 0.0]])).tolist() == [0, 1]
    line = np.column_stack([np.linspace(0, 1, 5), np.zeros(5)])
    assert hull_boundary(line).tolist() == [0, 1, 2, 3, 4]
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0.0]], dtype=float)
    assert hull_boundary(square).tolist() == [0, 1, 2, 3, 5]


@pytest.mark.parametrize("kwargs,field", [
    (dict(center=[0.0, np.nan]), "pose_space.center"), (dict(r_min=0.5, r_max=0.3), "pose_space.r_min"),
    (dict(r_min=0.0), "pose_space.r_min"), (dict(n_radii=0), "pose_space.n_radii"),
    (dict(step_deg=0.0), "pose_space.step_deg"), (dict(kind="square"), "pose_space.kind"),
    (dict(kind="section", section_deg=400.0), "pose_space.section_deg"),
    (dict(camera_height=np.inf), "pose_space.camera_height"),
])
def test_polar_grid_errors(kwargs, field):
    args = dict(center=[0.0, 0.0], r_min=0.3, r_max=0.5, n_radii=5, step_deg=15.0, kind="circle")
    args.update(kwargs)
    with pytest.raises(PlannerConfigError) as err:
        polar_grid(**args)
    assert err.value.field == field


@pytest.mark.parametrize("kwargs,field", [
    (dict(center=[0.0, 0.0]), "pose_space.center"), (dict(radii=[]), "pose_space.radii"),
    (dict(radii=[10.0, -1.0]), "pose_space.radii"), (dict(n_views=0), "pose_space.n_views"),
])
def test_shell_errors(kwargs, field):
    args = dict(center=[0.0, 0.0, 0.0], n_views=10, radii=[5.0, 6.0])
    args.update(kwargs)
    with pytest.raises(PlannerConfigError) as err:
        hemispherical_shells(**args)
    assert err.value.field == field


@pytest.mark.parametrize("positions,boundary,field", [
    (np.zeros((0, 3)), [0], "pose_space.positions"), (np.full((2, 2), np.nan), [0], "pose_space.positions"),
    (np.zeros((2, 4)), [0], "pose_space.positions"), (np.eye(2), [], "pose_space.boundary"),
    (np.eye(2), [5], "pose_space.boundary"),
])
def test_pose_space_validation(positions, boundary, field):
    with pytest.raises(PlannerConfigError) as err:
        PoseSpace(positions, np.zeros(positions.shape[1] if positions.ndim == 2 else 2), "custom", boundary)
    assert err.value.field == field


def test_pose_spaces_larger_than_max_poses_are_configuration_errors():
    from planner_core.errors import PlannerConfigError
    from planner_core.pose_spaces import MAX_POSES, hemispherical_shells, polar_grid
    with pytest.raises(PlannerConfigError, match="pose_space.step_deg"):
        polar_grid([0.0, 0.0], 0.3, 0.5, 5, 3.6e-48, kind="section")
    with pytest.raises(PlannerConfigError, match="pose_space.step_deg"):
        polar_grid([0.0, 0.0], 0.3, 0.5, 5, 1e-3, kind="circle")
    with pytest.raises(PlannerConfigError, match="pose_space.n_views"):
        hemispherical_shells([0.0, 0.0, 0.0], n_views=MAX_POSES + 1)
    assert polar_grid([0.0, 0.0], 0.3, 0.5, 5, 15.0, kind="circle").size == 5 * 24
