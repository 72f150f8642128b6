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


def launch_nodes(specs, run_dir, node_class, composition="node"):
    """``node_class`` (launch_ros.actions.Node) actions of NodeSpecs, each with the params file
    our launcher would write for it. With ``composition="robot"`` each robot's nodes become
    one ``robot_container`` action (no ``name``: a ``__node`` remap would rename every node
    in it), given every member's params file, as :class:`dhc_bringup.launcher.Supervisor`
    starts it."""
    from .team import process_groups, write_params_file
    nodes = []
    cwd = str(pathlib.Path(run_dir).resolve())
    for proc, members in process_groups(specs, composition):
        files = [str(write_params_file(m, params_file_path(run_dir, m), run_dir=run_dir)) for m in members]
        if members == [proc]:
            nodes.append(node_class(package=proc.package, executable=proc.executable, name=proc.name,
                                    namespace=proc.namespace, parameters=files, output="screen",
                                    emulate_tty=True, cwd=cwd))
        else:
            args = [a for m in members for a in ("--node", m.executable)]
            nodes.append(node_class(package=proc.package, executable=proc.executable, namespace=proc.namespace,
                                    arguments=args, parameters=files, output="screen", emulate_tty=True, cwd=cwd))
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


def composition(args):
    """The ``composition`` launch argument (``node`` or ``robot``), or the team file's when empty.

    Raises
    ------
    ValueError
        For any other value.
    """
    from . import team as team_mod
    value = str(args.get("composition", "")).strip()
    if not value:
        return team_mod.load_team(args["team_file"]).composition
    if value not in team_mod.COMPOSITIONS:
        raise ValueError(f"composition: expected one of {', '.join(team_mod.COMPOSITIONS)}, got {value!r}")
    return value
