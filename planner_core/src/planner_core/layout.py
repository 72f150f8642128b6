"""Physical layout of a planar (polar-grid, metric) scenario: does it fit the room?

A robot that observes a landmark stands on a pose of that landmark's local workspace; a
robot waits at its start (the depot) at the end. For the mission to be drivable:

* every landmark and every workspace pose lies inside the room (the closed outline named
  by ``layout.room``, when given);
* every workspace pose is at least ``clearance`` from every landmark (the robot's body
  must not hit a ball on its post, its own included);
* every robot start lies inside the room, at least ``clearance`` from every landmark,
  at least ``2 robot_radius`` from every other start and at least ``robot_radius`` from
  every workspace pose (a parked robot does not stand on a pose another robot may have
  to reach; the navigators' potential field keeps the bodies apart, and
  :mod:`planner_core.scenario_random` keeps ``2 robot_radius``).

:func:`layout_problems` returns every violation, each with the dotted field it concerns
(``landmarks[3]``, ``team.robots[1]``); :func:`check_layout` raises the first as a
:class:`~planner_core.errors.PlannerConfigError`. Scenarios with hemispherical shells
or in baseline units (§VI) have no physical layout and are not checked.
"""
from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError
from .pose_spaces import polar_grid

__all__ = ["LayoutSpec", "DEFAULT_LAYOUT", "workspace_positions", "layout_problems",
           "check_layout", "points_in_polygon", "is_physical"]


@dataclass(frozen=True, eq=False)
class LayoutSpec:
    """Layout rules of a scenario (its optional ``layout`` section).

    Attributes
    ----------
    room : str or None
        Name of the closed outline that bounds every landmark, pose and start.
    clearance : float
        Smallest distance of a workspace pose or a start from any landmark, m.
    robot_radius : float
        Robot footprint radius, m (starts keep ``2 robot_radius`` from other starts and
        ``robot_radius`` from workspace poses).
    """

    room: str = None
    clearance: float = 0.25
    robot_radius: float = 0.17


DEFAULT_LAYOUT = LayoutSpec()


def is_physical(scenario):
    """Whether the scenario has a physical layout to check (polar grids in metres)."""
    return scenario.units == "m" and all(t.kind == "polar_grid" for t in scenario.templates)


def workspace_positions(scenario):
    """The planar poses of every landmark's local workspace.

    Returns
    -------
    list of ndarray
        One ``(K_i, 2)`` array per landmark, in the scenario's landmark order, m.
    """
    out = []
    for lm in scenario.landmarks:
        t = scenario.template(lm.template)
        out.append(polar_grid(lm.mean[:2], t.r_min, t.r_max, t.n_radii, t.step_deg, t.shape,
                              heading_deg=lm.heading_deg, section_deg=t.section_deg,
                              camera_height=t.camera_height).positions)
    return out


def points_in_polygon(points, polygon, tol=1e-9):
    """Whether each point lies inside or on a closed polygon (even-odd rule).

    Parameters
    ----------
    points : array_like, shape ``(N, 2)``
    polygon : array_like, shape ``(K, 2)``
        Vertices in order; the last connects to the first.
    tol : float
        Points within this distance of an edge count as inside.

    Returns
    -------
    ndarray of bool, shape ``(N,)``
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    v = np.asarray(polygon, dtype=float).reshape(-1, 2)
    a, b = v, np.roll(v, -1, axis=0)
    x, y = p[:, 0:1], p[:, 1:2]
    crosses = ((a[:, 1] > y) != (b[:, 1] > y))
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    inside = (np.count_nonzero(crosses & (x < x_at), axis=1) % 2) == 1
    # on an edge: distance from the point to the segment below tol
    ab = b - a
    t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    d = np.linalg.norm(p[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=-1)
    return inside | (d.min(axis=1) <= tol)


def _room(scenario, spec):
    if spec.room is None:
        return None
    for o in scenario.outlines:
        if o.name == spec.room:
            return o.points
    raise PlannerConfigError("layout.room", f"no outline named {spec.room!r}")


def layout_problems(scenario, starts=None, start_field="team.robots", spec=None):
    """Every layout violation of a planar scenario (module docstring).

    Parameters
    ----------
    scenario : Scenario
    starts : array_like, shape ``(N, 2)``, optional
        Robot start positions, m; default: the scenario's ``team.robots`` starts.
    start_field : str
        Field prefix of the starts in the messages (``robots`` for a team file).
    spec : LayoutSpec, optional
        Default: the scenario's ``layout`` section.

    Returns
    -------
    list of (str, str)
        ``(field, message)`` pairs, landmarks first; empty when the layout is valid or the
        scenario has no physical layout.
    """
    if not is_physical(scenario):
        return []
    spec = spec or getattr(scenario, "layout", None) or DEFAULT_LAYOUT
    room = _room(scenario, spec)
    means = scenario.means[:, :2]
    ids = [lm.id for lm in scenario.landmarks]
    spaces = workspace_positions(scenario)
    problems = []
    for i, (lm, poses) in enumerate(zip(scenario.landmarks, spaces)):
        field = f"landmarks[{i}]"
        if room is not None and not points_in_polygon(means[i:i + 1], room)[0]:
            problems.append((field, f"landmark {lm.id} at ({means[i, 0]:.3f}, {means[i, 1]:.3f}) "
                                    f"is outside the room {spec.room!r}"))
            continue
        if room is not None:
            out = ~points_in_polygon(poses, room)
            if out.any():
                p = poses[np.flatnonzero(out)[0]]
                problems.append((field, f"{int(out.sum())} workspace poses of landmark {lm.id} are outside "
                                        f"the room {spec.room!r}, e.g. ({p[0]:.3f}, {p[1]:.3f})"))
                continue
        d = np.linalg.norm(poses[:, None, :] - means[None], axis=-1)      # (K, M)
        k, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k, j] < spec.clearance - 1e-9:
            who = "its own landmark" if j == i else f"landmark {ids[j]} ({scenario.landmarks[j].name})"
            problems.append((field, f"workspace pose ({poses[k, 0]:.3f}, {poses[k, 1]:.3f}) of landmark "
                                    f"{lm.id} is {d[k, j]:.3f} m from {who} (clearance {spec.clearance} m)"))
    if starts is None:
        starts = [r.start for r in scenario.team.robots]
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    all_poses = np.concatenate(spaces) if spaces else np.zeros((0, 2))
    owner = np.concatenate([np.full(len(s), i) for i, s in enumerate(spaces)]) if spaces else np.zeros(0, int)
    for n, s in enumerate(starts):
        field = f"{start_field}[{n}]"
        if room is not None and not points_in_polygon(s[None], room)[0]:
            problems.append((field, f"start ({s[0]:.3f}, {s[1]:.3f}) is outside the room {spec.room!r}"))
            continue
        dm = np.linalg.norm(means - s, axis=1)
        j = int(np.argmin(dm)) if len(dm) else -1
        if j >= 0 and dm[j] < spec.clearance - 1e-9:
            problems.append((field, f"start ({s[0]:.3f}, {s[1]:.3f}) is {dm[j]:.3f} m from landmark "
                                    f"{ids[j]} (clearance {spec.clearance} m)"))
            continue
        if len(all_poses):
            dp = np.linalg.norm(all_poses - s, axis=1)
            k = int(np.argmin(dp))
            if dp[k] < spec.robot_radius - 1e-9:
                problems.append((field, f"start ({s[0]:.3f}, {s[1]:.3f}) is {dp[k]:.3f} m from a workspace pose "
                                        f"of landmark {ids[owner[k]]} (a parked robot needs "
                                        f"{spec.robot_radius:.2f} m)"))
                continue
        for m in range(n):
            if np.linalg.norm(starts[m] - s) < 2 * spec.robot_radius - 1e-9:
                problems.append((field, f"start ({s[0]:.3f}, {s[1]:.3f}) is {np.linalg.norm(starts[m] - s):.3f} m "
                                        f"from the start of robot {m} (robots need {2 * spec.robot_radius:.2f} m)"))
                break
    return problems


def check_layout(scenario, starts=None, start_field="team.robots", spec=None):
    """Raise the first layout violation (:func:`layout_problems`).

    Raises
    ------
    PlannerConfigError
        ``field`` names the offending landmark (``landmarks[i]``) or start.
    """
    problems = layout_problems(scenario, starts, start_field, spec)
    if problems:
        field, message = problems[0]
        more = f" (and {len(problems) - 1} more layout problems)" if len(problems) > 1 else ""
        raise PlannerConfigError(field, message + more)
