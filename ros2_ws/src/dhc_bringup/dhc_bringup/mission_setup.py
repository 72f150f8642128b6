"""What a team needs before any node starts: its policy bundle, a drivable layout, and
(fake hardware) the fake cameras' bias model. Used by ``dhc-mission`` and ``dhc_launch``."""
import logging
import pathlib
import time

from . import team as team_mod

logger = logging.getLogger("dhc_mission")


def ensure_bundle(team, run_dir):
    """Path of the team's policy bundle, building it from the scenario if needed.

    Raises
    ------
    planner_core.errors.PlannerError
        If the scenario or bundle is invalid.
    """
    from planner_core.bundle import build_bundle, load_bundle
    if team.bundle is not None:
        load_bundle(team.bundle)  # validate before starting any node
        return pathlib.Path(team.bundle)
    from planner_core.scenario import load_scenario
    out = pathlib.Path(run_dir) / "bundle"
    logger.info("building the policy bundle of scenario %s into %s", team.scenario, out)
    t0 = time.monotonic()
    build_bundle(load_scenario(team.scenario), out, workers=2, progress=False)
    logger.info("bundle built in %.1f s", time.monotonic() - t0)
    load_bundle(out)
    return out


def check_team_layout(team, bundle):
    """Refuse robot start poses that collide with the scenario's layout.

    Every start must lie in the room, clear of every landmark, of every workspace pose and
    of the other starts (:mod:`planner_core.layout`).

    Raises
    ------
    TeamFileError
        Naming the robot (``robots[1].start_pose``) and the landmark it is too close to.
    """
    from planner_core.layout import layout_problems
    starts = [r.start_pose[:2] for r in team.robots]
    if bundle.scenario.dimension != 2:
        return
    for field, message in layout_problems(bundle.scenario, starts=starts, start_field="robots"):
        if field.startswith("robots["):
            raise team_mod.TeamFileError(f"{field}.start_pose", message)


def ensure_fake_bias(specs, run_dir, n_pairs=600, seed=0):
    """Fit the Appendix A bias model of the fake cameras (``dhc-fit-bias --synthetic``).

    Only for robots whose triangulation_kf has no ``bias_file``; all fake robots share one
    camera model, so one fit (``RUN_DIR/calibration/bias_fake.yaml``) serves them all.

    Returns
    -------
    dict
        ``{"triangulation_kf": {"bias_file": path}}`` or ``{}`` when nothing was needed.
    """
    tri = [s for s in specs if s.executable == "triangulation_kf" and not s.parameters.get("bias_file")]
    if not tri:
        return {}
    p = tri[0].parameters
    out = pathlib.Path(run_dir) / "calibration" / "bias_fake.yaml"
    out.parent.mkdir(parents=True, exist_ok=True)
    from dhc_hardware.vision import fit_bias_cli
    args = ["--synthetic", str(n_pairs), "--seed", str(seed), "--output", str(out),
            "--downsample", str(int(p.get("downsample", 24))),
            "--fov-deg", str(float(p.get("ideal_fov_deg", 60.0))),
            "--baseline", str(float(p.get("ideal_baseline_m", 0.12)))]
    logger.info("fitting the fake cameras' bias model from %d synthetic pairs", n_pairs)
    if fit_bias_cli.main(args) not in (0, None):
        raise RuntimeError("dhc-fit-bias failed")
    return {"triangulation_kf": {"bias_file": str(out)}}
