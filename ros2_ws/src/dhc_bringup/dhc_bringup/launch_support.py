"""Helpers shared by our launcher and the launch files of full ROS installs (no launch_ros here).

The launch files run under the interpreter of ``ros2 launch``: on a full install the
system Python, which sees the ROS packages, PyYAML and this workspace but not the
project's venv (planner_core, dhc_hardware, numpy 2, ...; docker/robot.Dockerfile). So
this module and everything the launch files import from it use only the standard
library, PyYAML and ``ament_index_python``; the policy bundle is checked or built by the
``dhc-plan`` executable (``$DHC_PLAN``, else ``dhc-plan`` on ``PATH``; the venv's) when
planner_core is not importable here (:func:`ensure_bundle`).
"""
import os
import pathlib
import shutil
import subprocess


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


def launch_nodes(specs, run_dir, node_class, composition="node"):
    """``node_class`` (launch_ros.actions.Node) actions of NodeSpecs, each with the same params
    files (:func:`params_files`) and remappings (e.g. a robot's ``mocap_topic``) as our
    launcher gives it. With ``composition="robot"`` each
    robot's nodes become one ``robot_container`` action (no ``name``: a ``__node`` remap would
    rename every node in it), given every member's params files, as
    :class:`dhc_bringup.launcher.Supervisor` starts it."""
    from .team import process_groups
    nodes = []
    cwd = str(pathlib.Path(run_dir).resolve())
    for proc, members in process_groups(specs, composition):
        files = [str(f) for m in members for f in params_files(m, run_dir)]
        remaps = list(dict.fromkeys(tuple(r) for m in members for r in m.remappings))
        if members == [proc]:
            nodes.append(node_class(package=proc.package, executable=proc.executable, name=proc.name,
                                    namespace=proc.namespace, parameters=files, remappings=remaps,
                                    output="screen", emulate_tty=True, cwd=cwd))
        else:
            args = [a for m in members for a in ("--node", m.executable)]
            nodes.append(node_class(package=proc.package, executable=proc.executable, namespace=proc.namespace,
                                    arguments=args, parameters=files, remappings=remaps, output="screen",
                                    emulate_tty=True, cwd=cwd))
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
    team = team_mod.load_team(args["team_file"])
    if args["use_fake_hardware"]:
        team = dataclasses.replace(team, use_fake_hardware=flag(args["use_fake_hardware"], "use_fake_hardware"))
    run_dir = pathlib.Path(args["run_dir"]).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    if args["bundle"]:
        team = dataclasses.replace(team, bundle=pathlib.Path(args["bundle"]).resolve())
    return team, run_dir, ensure_bundle(team, run_dir)


class BundleToolError(RuntimeError):
    """The policy bundle cannot be checked or built from this interpreter (no planner_core, no dhc-plan)."""


def _planner_core_importable():
    try:
        import planner_core.bundle  # noqa: F401
    except ImportError:
        return False
    return True


def dhc_plan_executable():
    """Path of ``dhc-plan``: ``$DHC_PLAN``, else found on ``PATH``; None if neither."""
    exe = os.environ.get("DHC_PLAN") or shutil.which("dhc-plan")
    return exe if exe and os.access(exe, os.X_OK) else None


def ensure_bundle(team, run_dir):
    """Path of the team's validated policy bundle, built from its scenario if it has none.

    In-process (:func:`dhc_bringup.mission_setup.ensure_bundle`) where planner_core is
    importable; otherwise with ``dhc-plan check`` / ``dhc-plan build`` in a subprocess.

    Raises
    ------
    BundleToolError
        Neither planner_core nor ``dhc-plan`` is available.
    RuntimeError
        ``dhc-plan`` refused the bundle or the scenario (its message included).
    """
    if _planner_core_importable():
        from .mission_setup import ensure_bundle as in_process
        return in_process(team, run_dir)
    exe = dhc_plan_executable()
    if exe is None:
        raise BundleToolError("planner_core is not importable by this interpreter and no dhc-plan executable "
                              "was found: set DHC_PLAN to the venv's dhc-plan (e.g. /opt/dhc/.venv/bin/dhc-plan) "
                              "or put it on PATH")
    if team.bundle is None:
        out = pathlib.Path(run_dir) / "bundle"
        build = subprocess.run([exe, "build", str(team.scenario), "-o", str(out), "--workers", "2",
                                "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if build.returncode != 0:
            raise RuntimeError(f"dhc-plan build {team.scenario} failed (exit {build.returncode}): "
                               f"{build.stderr.strip()[-2000:]}")
        bundle = out
    else:
        bundle = pathlib.Path(team.bundle)
    check = subprocess.run([exe, "check", str(bundle)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
    if check.returncode != 0:
        raise RuntimeError(f"dhc-plan check {bundle} failed (exit {check.returncode}): {check.stderr.strip()}")
    return bundle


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
