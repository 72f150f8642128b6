"""planner_core.scenario_random and ``dhc-plan scenario``: random layouts that are valid."""
import json

import numpy as np
import pytest
import yaml

from planner_core.cli import main as dhc_plan
from planner_core.clustering import bisect_clusters
from planner_core.errors import PlannerConfigError
from planner_core.layout import layout_problems, workspace_positions
from planner_core.scenario import load_scenario
from planner_core.scenario_random import (DETECTOR_COLORS, fake_team_document, random_layout,
                                          scenario_document)


@pytest.mark.parametrize("robots,balls,w,h,clusters", [(1, 3, 2.4, 2.0, 2), (2, 5, 3.0, 2.4, 3),
                                                       (3, 6, 3.0, 2.4, 4), (4, 7, 3.6, 3.0, 7),
                                                       (4, 4, 3.4, 2.8, 2), (2, 8, 3.4, 3.0, None)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generated_layouts_load_and_fit(robots, balls, w, h, clusters, seed):
    layout = random_layout(robots, balls, w, h, seed)
    doc = scenario_document(layout, "t", w, h, clusters=clusters)
    s = load_scenario(doc)                                  # includes the layout check
    assert len(s.landmarks) == balls and len(s.team.robots) == robots
    assert layout_problems(s) == []
    assert [lm.color for lm in s.landmarks] == list(DETECTOR_COLORS[:balls])
    spaces = workspace_positions(s)
    means = s.means[:, :2]
    for i, poses in enumerate(spaces):                       # generator's own, stricter rules
        assert np.all(np.abs(poses) <= np.array([w, h]) / 2 - 0.17 + 1e-9)
        assert np.min(np.linalg.norm(poses[:, None] - means[None], axis=-1)) >= 0.30 - 1e-9
        starts = np.array([r.start for r in s.team.robots])
        assert np.min(np.linalg.norm(poses[:, None] - starts[None], axis=-1)) >= 0.34 - 1e-9
        for j, other in enumerate(spaces):
            if j != i:
                assert np.min(np.linalg.norm(poses[:, None] - other[None], axis=-1)) >= 0.05 - 1e-9
    if clusters is not None:
        c = s.clustering
        assert len(bisect_clusters(means, c.max_size, axis=c.axis, split=c.split)) == clusters


def test_same_seed_same_layout_other_seed_other_layout():
    a, b = random_layout(3, 6, 3.0, 2.4, 7), random_layout(3, 6, 3.0, 2.4, 7)
    assert a == b
    assert random_layout(3, 6, 3.0, 2.4, 8) != a


@pytest.mark.parametrize("args,field", [((0, 3, 3.0, 3.0), "robots"), ((2, 9, 3.0, 3.0), "landmarks"),
                                        ((2, 3, 1.0, 3.0), "room.width"), ((12, 3, 3.0, 3.0), "robots"),
                                        ((2, 8, 1.6, 1.6), "landmarks")])
def test_impossible_requests_are_refused_with_the_field(args, field):
    with pytest.raises(PlannerConfigError) as exc:
        random_layout(*args, seed=0, restarts=20)
    assert exc.value.field == field


def test_the_colours_are_the_detectors():
    from dhc_hardware.vision.colors import default_color_table
    assert set(DETECTOR_COLORS) == set(default_color_table().names)


def test_fake_team_document_is_a_valid_team_file(tmp_path):
    from dhc_bringup.team import load_team
    layout = random_layout(3, 4, 3.0, 2.4, 1)
    (tmp_path / "scenario.yaml").write_text(yaml.safe_dump(scenario_document(layout, "t", 3.0, 2.4)))
    (tmp_path / "team.yaml").write_text(yaml.safe_dump(fake_team_document(layout, "scenario.yaml", "x", seed=5)))
    team = load_team(tmp_path / "team.yaml")
    assert team.robot_names == ["r1", "r2", "r3"] and team.use_fake_hardware and team.lifecycle_manager
    assert team.fake_world == {"seed": 5}
    np.testing.assert_allclose([r.start_pose for r in team.robots], layout["starts"], atol=1e-4)


def test_cli_random_then_check(tmp_path, capsys):
    out = tmp_path / "layout"
    assert dhc_plan(["scenario", "random", "--robots", "3", "--landmarks", "6", "--room", "3.0", "2.4",
                     "--seed", "0", "--clusters", "4", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert len(summary["clusters"]) == 4 and summary["landmarks"] == 6
    assert (out / "scenario.yaml").exists() and (out / "team.yaml").exists()
    assert dhc_plan(["scenario", "check", str(out / "scenario.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["clusters"] == summary["clusters"]
    doc = yaml.safe_load((out / "scenario.yaml").read_text())
    doc["landmarks"][2]["mean"] = doc["landmarks"][3]["mean"]       # two balls on one post
    (out / "bad.yaml").write_text(yaml.safe_dump(doc))
    assert dhc_plan(["scenario", "check", str(out / "bad.yaml")]) == 2
    err = capsys.readouterr().err
    assert "landmarks[2]" in err and "outside the room" in err
