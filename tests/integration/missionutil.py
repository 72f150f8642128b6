"""Helpers of the mission tests: run ``dhc-mission`` on a team file, edit team files, and
drive a fault into a running team."""
import json
import math
import os
import subprocess

import yaml
from scipy import stats

from rosutil import ROOT, node_executable, spin_until

LAB_TEAM = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "config" / "lab_fake_team.yaml"
MIXED_TEAM = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "config" / "lab_fake_mixed_team.yaml"
#: 99.9 % quantile of the chi-square distribution with 3 degrees of freedom (NEES bound)
NEES_999 = stats.chi2.ppf(0.999, 3)


def mission_command(team, run_dir, *extra, time_limit=280):
    """The ``dhc-mission`` command line for ``team`` writing to ``run_dir``."""
    return [str(node_executable("dhc_bringup", "dhc-mission")), "--team", str(team),
            "--run-dir", str(run_dir), "--time-limit", str(time_limit), *extra]


def run_mission(team, run_dir, *extra, time_limit=280, timeout=None):
    """Run a mission to its end; returns the process and its summary (None if not written)."""
    timeout = time_limit + 140 if timeout is None else timeout
    proc = subprocess.run(mission_command(team, run_dir, *extra, time_limit=time_limit),
                          capture_output=True, text=True, timeout=timeout, env=os.environ.copy())
    summary = run_dir / "summary.json"
    return proc, (json.loads(summary.read_text()) if summary.exists() else None)


def team_file(tmp_path, base=LAB_TEAM, **changes):
    """A copy of team file ``base`` in ``tmp_path`` with top-level keys replaced."""
    doc = yaml.safe_load(base.read_text())
    doc["parameters"] = [str(base.parent / p) for p in doc["parameters"]]
    doc.update(changes)
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


class WheelDropRun:
    """What a wheel drop injected into one driving robot of a running team produced."""

    def __init__(self, hazards, drift_m, all_alive, log, exit_codes):
        self.hazards = hazards          # CreateHazards received after the fault
        self.drift_m = drift_m          # true base motion over 3 s after Passive was reported [m]
        self.all_alive = all_alive      # every node still running after the fault
        self.log = log                  # the robot's base driver log
        self.exit_codes = exit_codes    # node label -> exit code at shutdown


def wheel_drop_mid_mission(team_path, robot, driver_node, run_dir):
    """Start the team of ``team_path``, wait until ``robot`` drives, lift its wheels through
    the fake world's fault topic, and record what follows (see :class:`WheelDropRun`)."""
    import rclpy
    from dhc_bringup import team as team_mod
    from dhc_bringup.launcher import Supervisor
    from dhc_bringup.mission_setup import ensure_bundle, ensure_fake_bias
    from dhc_interfaces.msg import CreateHazards
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String
    run_dir.mkdir()
    team = team_mod.load_team(team_path)
    bundle = ensure_bundle(team, run_dir)
    specs = team_mod.node_specs(team, bundle, run_dir)
    specs = team_mod.node_specs(team, bundle, run_dir, extra=ensure_fake_bias(specs, run_dir))
    sup = Supervisor(specs, run_dir).start()
    rclpy.init()
    node = rclpy.create_node("hazard_test")
    try:
        hz, poses = [], []
        node.create_subscription(CreateHazards, f"/{robot}/hazards", hz.append, 10)
        node.create_subscription(PoseStamped, f"/{robot}/fake/base_truth", poses.append, 10)
        fault = node.create_publisher(String, "/fake_world/fault", 10)

        def xy():
            return poses[-1].pose.position.x, poses[-1].pose.position.y

        assert spin_until(node, lambda: len(poses) > 0, 60)
        start = xy()
        assert spin_until(node, lambda: math.dist(start, xy()) > 0.05, 90)   # driving its mission
        for _ in range(5):
            fault.publish(String(data=f"{robot} wheel_drop 1"))
            spin_until(node, lambda: False, 0.1)
        assert spin_until(node, lambda: hz and hz[-1].oi_mode == CreateHazards.OI_MODE_PASSIVE, 10)
        spin_until(node, lambda: False, 0.5)
        p0 = xy()
        spin_until(node, lambda: False, 3.0)
        drift = math.dist(p0, xy())
        alive = sorted(sup.alive()) == sorted(n.label for n in sup.nodes)
        log = (run_dir / "logs" / f"{robot}__{driver_node}.log").read_text()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        codes = sup.stop()
    return WheelDropRun(hz, drift, alive, log, codes)


def replay_every_robot(run_dir, robots):
    """Replay every robot of a finished run's bag (images mode, ``dhc-replay``'s engine) and
    write the outcome to ``RUN_DIR/replay.json``; returns ``{robot: outcome}``.

    An outcome holds ``matches`` (the last recorded estimates reproduced within 1e-9),
    ``max_mean_diff_m``, ``pairs``, ``fused``, ``pair_differences`` (each named pair and
    why), ``unexplained`` (landmarks whose estimate differs while no named pair involves
    their colour) and ``skipped`` (why a robot could not be replayed: nothing recorded).
    """
    from dhc_hardware.errors import HardwareConfigError
    from dhc_replay.engine import read_bag, replay_bag
    bag = run_dir / "bag"
    source = read_bag(bag)
    out = {}
    for robot in robots:
        try:
            res = replay_bag(bag, robot=robot, run_dir=run_dir, source=source)
        except HardwareConfigError as exc:
            if "no image pairs or observations" not in str(exc):
                raise
            out[robot] = {"skipped": str(exc)}         # e.g. killed before its first capture
            continue
        d = res.differences() or {}
        named = {c for p in res.pair_differences for c in p["replayed"] + p["recorded"]}
        unexplained = []
        for lid, mine in res.estimates.items():
            theirs = (res.recorded or {}).get(lid)
            if theirs is None:
                continue
            differs = (max(abs(a - b) for a, b in zip(mine["mean"], theirs["mean"])) > 1e-9
                       or mine["n_observations"] != theirs["n_observations"])
            if differs and mine["color"] not in named:
                unexplained.append(lid)
        out[robot] = {"matches": res.matches_recorded(), "max_mean_diff_m": d.get("max_mean_diff_m"),
                      "pairs": res.pairs, "fused": res.fused, "pair_differences": res.pair_differences,
                      "unexplained": unexplained, "warnings": res.warnings, "skipped_pairs": res.skipped,
                      "decision_records": res.decision_records, "decision_gaps": res.decision_gaps}
    (run_dir / "replay.json").write_text(json.dumps(out, indent=1))
    return out


def check_replays(out):
    """Every replayed robot reproduces its recorded estimates, or every landmark that differs
    is named by a pair difference with a reason (issue 16: 'the replay says which pair and why')."""
    for robot, o in out.items():
        if "skipped" in o:
            continue
        assert o["matches"] or (o["pair_differences"] and not o["unexplained"]), (robot, o)
        for p in o["pair_differences"]:
            assert p["reason"], (robot, p)
