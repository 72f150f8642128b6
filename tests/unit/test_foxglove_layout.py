"""dhc_visualization.foxglove_layout: the shipped Foxglove layout is the generated one and
shows what a user needs (3D markers and paths, both cameras per robot, error plots)."""
import json
import pathlib

import pytest

pytest.importorskip("foxglove.layouts")

from dhc_visualization import foxglove_layout as fl  # noqa: E402

SHIPPED = (pathlib.Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "dhc_visualization" / "config"
           / "dhc_foxglove_layout.json")


def test_shipped_layout_is_the_generated_one(tmp_path):
    assert fl.main(["--robots", "r1", "r2", "-o", str(tmp_path / "l.json")]) == 0
    assert json.loads((tmp_path / "l.json").read_text()) == json.loads(SHIPPED.read_text())


def test_layout_shows_markers_cameras_and_errors():
    doc = json.loads(fl.team_layout(["r1", "r2", "r3"]).to_json())
    text = json.dumps(doc)
    assert fl.MARKERS_TOPIC in text and "/r3/mocap/pose" in text
    for r in ("r1", "r2", "r3"):
        for side in ("left", "right"):
            assert f'"/{r}/stereo/{side}/image_raw"' in text and f'"/{r}/stereo/{side}/camera_info"' in text
    (script,) = doc["userScripts"].values()
    src = script["sourceCode"]
    assert f'export const output = "{fl.ERROR_TOPIC}"' in src
    for r in ("r1", "r2", "r3"):
        assert f'"/{r}/landmarks/estimates"' in src
    assert f'"{fl.TRUTH_TOPIC}"' in src
    # the plot reads what the script publishes
    assert f"{fl.ERROR_TOPIC}.errors[:].error_m" in text and f"{fl.ERROR_TOPIC}.errors[:].bound_3sigma_m" in text


def test_layout_follows_the_map_frame_parameter(tmp_path):
    assert fl.main(["--robots", "r1", "--map-frame", "world", "-o", str(tmp_path / "w.json")]) == 0
    text = (tmp_path / "w.json").read_text()
    assert '"followTf":"world"' in text.replace(" ", "") and '"followTf":"map"' not in text.replace(" ", "")
    default = fl.team_layout(["r1"]).to_json().replace(" ", "")
    assert '"followTf":"map"' in default
