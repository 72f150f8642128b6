"""Helpers shared by our launcher and the launch files of full ROS installs (no launch_ros here)."""
import pathlib


def flag(value, name):
    """A launch argument string as a bool; raises ValueError naming the argument otherwise."""
    v = str(value).strip().lower()
    if v in ("true", "1", "yes", "on"):
        return True
    if v in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"{name}: expected true or false, got {value!r}")


def params_file_path(run_dir, spec):
    """Where a node's ``--params-file`` goes: ``RUN_DIR/params/<robot|world>__<node>.yaml``."""
    stem = f"{spec.namespace.strip('/') or 'world'}__{spec.name}"
    return pathlib.Path(run_dir) / "params" / f"{stem}.yaml"


def launch_nodes(specs, run_dir, node_class):
    """``node_class`` (launch_ros.actions.Node) actions of NodeSpecs, each with the params file
    and the remappings (e.g. a robot's ``mocap_topic``) our launcher gives it."""
    from .team import write_params_file
    nodes = []
    for spec in specs:
        pfile = write_params_file(spec, params_file_path(run_dir, spec), run_dir=run_dir)
        nodes.append(node_class(package=spec.package, executable=spec.executable, name=spec.name,
                                namespace=spec.namespace, parameters=[str(pfile)],
                                remappings=[tuple(r) for r in spec.remappings], output="screen",
                                emulate_tty=True, cwd=str(pathlib.Path(run_dir).resolve())))
    return nodes


def team_bundle_run_dir(args):
    """The team file, run directory and bundle named by launch argument values.

    ``args`` holds ``team_file``, ``use_fake_hardware`` (empty = as in the team file),
    ``run_dir`` and ``bundle`` (empty = the team's bundle, or built from its scenario).

    Returns
    -------
    (TeamSpec, pathlib.Path run_dir, pathlib.Path bundle)
    """
    import dataclasses

    from . import team as team_mod
    from .mission_setup import ensure_bundle
    team = team_mod.load_team(args["team_file"])
    if args["use_fake_hardware"]:
        team = dataclasses.replace(team, use_fake_hardware=flag(args["use_fake_hardware"], "use_fake_hardware"))
    run_dir = pathlib.Path(args["run_dir"]).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    bundle = pathlib.Path(args["bundle"]).resolve() if args["bundle"] else ensure_bundle(team, run_dir)
    return team, run_dir, bundle
