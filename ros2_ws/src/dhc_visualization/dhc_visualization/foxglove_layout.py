"""The Foxglove layout of a team: 3D view, both cameras, per-landmark error plots.

``dhc-foxglove-layout --robots r1 r2 -o layout.json`` writes it (built with
``foxglove.layouts`` of foxglove-sdk); ``config/dhc_foxglove_layout.json`` is the one of
the lab team (r1, r2). In Foxglove: *Layouts -> Import from file*. It has

* a 3D panel on ``/mission/markers`` (landmarks, their 3-sigma ellipsoids, truth, robot
  paths and tasks, from ``mission_markers``) and every robot's ``mocap/pose``;
* per robot, a tab with its left and right camera (``stereo/*/image_raw``);
* a plot of every landmark's estimation error per robot, |estimate - truth| (m), and
  its 3-sigma bound, computed by a user script (``dhc_landmark_errors``) from the
  robots' ``landmarks/estimates`` and the fake world's ``/fake_world/landmarks`` (the
  truth; on real hardware, publish the surveyed positions there).
"""
import argparse
import pathlib
import sys

#: Topic the user script publishes (inside Foxglove only).
ERROR_TOPIC = "/studio_script/dhc_landmark_errors"
TRUTH_TOPIC = "/fake_world/landmarks"
MARKERS_TOPIC = "/mission/markers"

_SCRIPT = """// dhc: per-landmark estimation error |estimate - truth| and its 3-sigma bound, per robot.
import { Input } from "./types";

export const inputs = [__INPUTS__];
export const output = "__OUTPUT__";

type Output = { errors: { key: string; robot: string; landmark: number; error_m: number; bound_3sigma_m: number }[] };

const truth = new Map<number, { x: number; y: number; z: number }>();
const latest = new Map<string, { key: string; robot: string; landmark: number; error_m: number; bound_3sigma_m: number }>();

export default function script(event: Input<any>): Output | undefined {
  const msg: any = event.message;
  if (event.topic === "__TRUTH__") {
    for (const e of msg.estimates) truth.set(e.landmark_id, e.position);
    return undefined;
  }
  const robot = event.topic.split("/")[1];
  for (const e of msg.estimates) {
    const t = truth.get(e.landmark_id);
    if (t === undefined || e.n_observations === 0) continue;
    const dx = e.position.x - t.x, dy = e.position.y - t.y, dz = e.position.z - t.z;
    const c = e.covariance;
    const key = `${robot}_${e.landmark_id}`;
    latest.set(key, { key, robot, landmark: e.landmark_id, error_m: Math.sqrt(dx * dx + dy * dy + dz * dz),
                      bound_3sigma_m: 3 * Math.sqrt(Math.max(c[0] + c[4] + c[8], 0)) });
  }
  return { errors: Array.from(latest.values()) };
}
"""


def landmark_error_script(robot_names):
    """TypeScript source of the ``dhc_landmark_errors`` user script."""
    inputs = ", ".join(f'"/{r}/landmarks/estimates"' for r in robot_names) + f', "{TRUTH_TOPIC}"'
    return (_SCRIPT.replace("__INPUTS__", inputs).replace("__OUTPUT__", ERROR_TOPIC)
            .replace("__TRUTH__", TRUTH_TOPIC))


def team_layout(robot_names, map_frame="map"):
    """The layout (``foxglove.layouts.Layout``) of a team; the 3D panel follows ``map_frame``
    (the team's ``map_frame`` parameter: the root of every robot's TF tree).

    Raises
    ------
    RuntimeError
        Without the foxglove-sdk package.
    """
    try:
        import foxglove.layouts as fl
    except ImportError:
        raise RuntimeError("the Foxglove layout needs the foxglove-sdk package (pip install foxglove-sdk)") from None
    topics = {MARKERS_TOPIC: fl.BaseRendererRosMarkerTopicSettings(visible=True)}
    for r in robot_names:
        topics[f"/{r}/mocap/pose"] = fl.BaseRendererPoseTopicSettings(visible=True, type="arrow")
    three_d = fl.ThreeDeePanel(title=f"team ({map_frame} frame)",
                               config=fl.ThreeDeeConfig(follow_tf=map_frame, topics=topics))
    cams = fl.TabContainer(tabs=[
        fl.TabItem(title=f"{r} cameras", content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=fl.ImagePanel(title=f"{r} {side}", config=fl.ImageConfig(
                image_mode=fl.ImageModeConfig(image_topic=f"/{r}/stereo/{side}/image_raw",
                                              calibration_topic=f"/{r}/stereo/{side}/camera_info"))))
            for side in ("left", "right")]))
        for r in robot_names])
    errors = fl.PlotPanel(title="landmark error |estimate - truth| [m] and 3-sigma bound", config=fl.PlotConfig(
        show_legend=True, paths=[
            fl.PlotSeries(value=f"{ERROR_TOPIC}.errors[:].error_m", label="error [m]",
                          dynamic_label_field="key", array_expansion="byIndex"),
            fl.PlotSeries(value=f"{ERROR_TOPIC}.errors[:].bound_3sigma_m", label="3-sigma [m]",
                          dynamic_label_field="key", array_expansion="byIndex", line_style="dashed"),
        ]))
    content = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=three_d),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=cams), fl.SplitItem(content=errors)])),
    ])
    return fl.Layout(content=content, user_scripts={"dhc_landmark_errors": fl.UserScript(
        name="dhc landmark errors", source_code=landmark_error_script(robot_names))})


def main(argv=None):
    """``dhc-foxglove-layout``: write a team's Foxglove layout JSON."""
    p = argparse.ArgumentParser(prog="dhc-foxglove-layout", description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", default=["r1", "r2"], help="robot names (default: r1 r2)")
    p.add_argument("--map-frame", default="map", help="frame the 3D panel follows (default: map)")
    p.add_argument("-o", "--output", required=True, help="layout file to write (.json)")
    args = p.parse_args(argv)
    try:
        text = team_layout(args.robots, args.map_frame).to_json()
    except RuntimeError as exc:
        print(f"dhc-foxglove-layout: {exc}", file=sys.stderr)
        return 2
    out = pathlib.Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    print(f"wrote {out}: open it in Foxglove with Layouts -> Import from file")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
