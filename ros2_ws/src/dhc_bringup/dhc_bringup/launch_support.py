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


class MissingConfigError(FileNotFoundError):
    """A node package does not ship its ``config/<node>.yaml`` (not built / installed?)."""


def node_config_file(package, executable):
    """The params file a node package ships with its defaults: ``share/<package>/config/<executable>.yaml``.

    Raises
    ------
    MissingConfigError
        If the package is not installed or ships no such file.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        path = pathlib.Path(get_package_share_directory(package)) / "config" / f"{executable}.yaml"
    except PackageNotFoundError:
        raise MissingConfigError(f"package {package!r} not found (is ros2_ws built and sourced?)") from None
    if not path.is_file():
        raise MissingConfigError(f"{package} ships no config/{executable}.yaml at {path}")
    return path


def params_files(spec, run_dir):
    """The ``--params-file`` arguments of one node, in order (later files override earlier ones).

    1. the node package's shipped defaults (:func:`node_config_file`);
    2. the run's file for this node, ``RUN_DIR/params/<robot>__<node>.yaml``: the team's
       parameter files, the robot's overrides and the mission's values merged
       (:func:`dhc_bringup.team.write_params_file`; ``dhc-replay`` reads it).

    Returns
    -------
    list of pathlib.Path
    """
    from .team import write_params_file
    pfile = write_params_file(spec, params_file_path(run_dir, spec), run_dir=run_dir)
    return [pathlib.Path(node_config_file(spec.package, spec.executable)), pfile.resolve()]


def launch_nodes(specs, run_dir, node_class):
    """``node_class`` (launch_ros.actions.Node) actions of NodeSpecs, each with the same params
    files as our launcher gives it (:func:`params_files`)."""
    nodes = []
    for spec in specs:
        files = params_files(spec, run_dir)
        nodes.append(node_class(package=spec.package, executable=spec.executable, name=spec.name,
                                namespace=spec.namespace, parameters=[str(f) for f in files], output="screen",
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
