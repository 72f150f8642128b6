"""Start every node of a team as its own process, supervise them, stop them cleanly.

This is what ``ros2 launch`` does on a full ROS install; launch/launch_ros are not
available from pip, so tests, CI and the demo use this launcher. It reads the same
team file (:mod:`dhc_bringup.team`) as the launch files in ``launch/``.

Each node runs as ``<prefix>/lib/<package>/<executable> --ros-args -r __ns:=/<robot>
-r __node:=<name> --params-file <share>/<package>/config/<name>.yaml --params-file
<run_dir>/params/<robot>__<name>.yaml`` (the package's shipped defaults, then the team's
values: :func:`dhc_bringup.launch_support.params_files`; plus ``-r from:=to`` for each of
its :attr:`~dhc_bringup.team.NodeSpec.remappings`, e.g. a robot's ``mocap_topic``); its output
goes to ``<run_dir>/logs/<robot>__<name>.log``. A node that exits while the team is
running is reported (log line and :attr:`Supervisor.deaths`); on Ctrl-C (SIGINT) or
SIGTERM every node gets SIGINT, then SIGTERM, then SIGKILL after the grace periods.

With ``composition="robot"`` (team file ``composition: robot``) the nodes of each robot
run in one ``robot_container`` process (:mod:`dhc_bringup.robot_container`)::

    robot_container --node create_driver ... --ros-args -r __ns:=/<robot> \
        --params-file <run_dir>/params/<robot>__create_driver.yaml ...

with the same parameter files; its output goes to ``<run_dir>/logs/<robot>__robot_container.log``
(every line tagged with its node's logger name), and it is supervised, reported and killed
as ``/<robot>/robot_container``: a crash of any node in it takes the robot's every node down.
"""
import argparse
import dataclasses
import logging
import os
import pathlib
import signal
import subprocess
import sys
import time

from . import team as team_mod
from . import launch_support

logger = logging.getLogger("dhc_launch")


class LaunchError(RuntimeError):
    """A node cannot be started (missing executable, bad parameters)."""


def executable_path(package, executable):
    """Path of a node executable, as ``ros2 run`` finds it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = pathlib.Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise LaunchError(f"package {package!r} not found (is ros2_ws built and sourced?)") from None
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise LaunchError(f"executable {executable!r} of package {package!r} not found at {path}")
    return path


@dataclasses.dataclass
class ManagedNode:
    """A started node process."""

    spec: team_mod.NodeSpec        # the process (a container's own spec when composed)
    process: subprocess.Popen
    log_path: pathlib.Path
    started_at: float
    exit_code: int | None = None
    members: tuple = ()            # NodeSpecs run in this process (composed robot); () = spec alone

    @property
    def label(self):
        return f"{self.spec.namespace.rstrip('/')}/{self.spec.name}"


class Supervisor:
    """Runs and supervises a set of node processes.

    Parameters
    ----------
    specs : list of NodeSpec
    run_dir : path-like
        Parameter files go to ``run_dir/params``, logs to ``run_dir/logs``.
    env : dict, optional
        Environment of the nodes (default: this process's environment).
    composition : str, optional
        ``node`` (default): a process per node; ``robot``: a process per robot
        (:func:`dhc_bringup.team.process_groups`).
    """

    def __init__(self, specs, run_dir, env=None, composition=team_mod.DEFAULT_COMPOSITION):
        self.specs = list(specs)
        self.groups = team_mod.process_groups(self.specs, composition)
        self.run_dir = pathlib.Path(run_dir)
        self.env = dict(os.environ if env is None else env)
        self.nodes = []
        self.deaths = []
        self._stopping = False

    def start(self):
        """Start every node (in order); raises LaunchError before starting any if one is missing."""
        paths = [executable_path(s.package, s.executable) for s, _ in self.groups]
        for s in self.specs:              # every node's shipped defaults, before starting any
            try:
                launch_support.node_config_file(s.package, s.executable)
            except launch_support.MissingConfigError as exc:
                raise LaunchError(str(exc)) from None
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        for (spec, members), exe in zip(self.groups, paths):
            if members == [spec]:
                self.nodes.append(self._spawn(spec, exe))
            else:
                self.nodes.append(self._spawn_container(spec, members, exe))
        return self

    def _spawn(self, spec, exe):
        # paths inside the run are written relative to it, and the node runs in it
        files = launch_support.params_files(spec, self.run_dir)
        cmd = [str(exe), "--ros-args", "-r", f"__ns:={spec.namespace}", "-r", f"__node:={spec.name}"]
        for f in files:
            cmd += ["--params-file", str(f)]
        for src, dst in spec.remappings:
            cmd += ["-r", f"{src}:={dst}"]
        return self._popen(spec, cmd, self.run_dir / "logs" / f"{files[-1].stem}.log")

    def _spawn_container(self, spec, members, exe):
        """One process for ``members`` (one robot's nodes): the global ``__ns`` remap, every
        member's params files and remappings; no ``__node`` remap (it would rename every node)."""
        cmd = [str(exe)]
        for m in members:
            cmd += ["--node", m.executable]
        cmd += ["--ros-args", "-r", f"__ns:={spec.namespace}"]
        for m in members:
            for f in launch_support.params_files(m, self.run_dir):
                cmd += ["--params-file", str(f)]
        for src, dst in dict.fromkeys(tuple(r) for m in members for r in m.remappings):
            cmd += ["-r", f"{src}:={dst}"]
        log_path = self.run_dir / "logs" / f"{launch_support.params_file_path(self.run_dir, spec).stem}.log"
        node = self._popen(spec, cmd, log_path)
        node.members = tuple(members)
        return node

    def _popen(self, spec, cmd, log_path):
        log = open(log_path, "ab")
        try:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    env=self.env, start_new_session=True, cwd=str(self.run_dir))
        finally:
            log.close()
        logger.info("started %s/%s (pid %d)", spec.namespace.rstrip("/"), spec.name, proc.pid)
        return ManagedNode(spec, proc, log_path, time.monotonic())

    def poll(self):
        """Check the processes; report and return the nodes that exited since the last call."""
        died = []
        for node in self.nodes:
            if node.exit_code is None:
                code = node.process.poll()
                if code is not None:
                    node.exit_code = code
                    died.append(node)
                    if not self._stopping:
                        self.deaths.append((node.label, code))
                        tail = _tail(node.log_path)
                        logger.error("node %s died with exit code %d; last log lines:\n%s",
                                     node.label, code, tail)
        return died

    def alive(self, namespace=None):
        """Labels of the nodes still running (optionally only of one robot namespace)."""
        self.poll()
        return [n.label for n in self.nodes if n.exit_code is None
                and (namespace is None or n.spec.namespace == namespace)]

    def cpu_seconds(self):
        """CPU time (user + system, s) used so far by each running node, including its children."""
        import psutil
        out = {}
        for n in self.nodes:
            if n.exit_code is not None:
                continue
            try:
                proc = psutil.Process(n.process.pid)
                total = sum(proc.cpu_times()[:2])
                for child in proc.children(recursive=True):
                    total += sum(child.cpu_times()[:2])
                out[n.label] = total
            except psutil.Error:
                pass
        return out

    def kill_namespace(self, namespace, sig=signal.SIGKILL):
        """Send ``sig`` to every node of one robot (used to simulate a robot failure)."""
        for n in self.nodes:
            if n.spec.namespace == namespace and n.exit_code is None:
                try:
                    os.killpg(n.process.pid, sig)
                except ProcessLookupError:
                    pass

    def stop(self, grace_s=8.0):
        """Stop every node: SIGINT, then SIGTERM, then SIGKILL. Returns {label: exit code}."""
        self._stopping = True
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)):
            running = [n for n in self.nodes if n.process.poll() is None]
            if not running:
                break
            if sig == signal.SIGKILL:
                self._dump_stacks(running)
            for n in running:
                try:
                    os.killpg(n.process.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(n.process.poll() is None for n in running):
                time.sleep(0.05)
        codes = {}
        for n in self.nodes:
            n.exit_code = n.process.poll()
            codes[n.label] = n.exit_code
        return codes


    def _dump_stacks(self, nodes):
        """Ask nodes that did not stop to write their threads' stacks to their logs (SIGUSR1)."""
        for n in nodes:
            logger.error("node %s did not stop after SIGINT and SIGTERM; its stacks go to %s",
                         n.label, n.log_path)
            try:
                os.kill(n.process.pid, signal.SIGUSR1)
            except ProcessLookupError:
                pass
        time.sleep(0.5)


def _tail(path, lines=15):
    try:
        return "\n".join(pathlib.Path(path).read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="dhc_launch", description=__doc__.splitlines()[0])
    p.add_argument("--team", required=True, help="team description YAML")
    p.add_argument("--run-dir", required=True, help="directory for parameters, logs and devices")
    p.add_argument("--bundle", help="policy bundle (default: the team's bundle, or built from its scenario)")
    p.add_argument("--on-node-exit", choices=("continue", "shutdown"), default="continue",
                   help="what to do when a node dies (default: report it and continue)")
    return p.parse_args(argv)


def main(argv=None):
    """``dhc_launch --team TEAM.yaml --run-dir DIR``: run the team until Ctrl-C."""
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[dhc_launch] %(levelname)s %(message)s")
    from .mission_setup import ensure_bundle
    run_dir = pathlib.Path(args.run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        team = team_mod.load_team(args.team)
        bundle = pathlib.Path(args.bundle).resolve() if args.bundle else ensure_bundle(team, run_dir)
        sup = Supervisor(team_mod.node_specs(team, bundle, run_dir), run_dir,
                         composition=team.composition).start()
    except (team_mod.TeamFileError, LaunchError) as exc:
        logger.error("%s", exc)
        return 2
    stop = {"flag": False}

    def _handler(signum, frame):
        stop["flag"] = True

    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    while not stop["flag"]:
        died = sup.poll()
        if died and args.on_node_exit == "shutdown":
            break
        if not sup.alive():
            break
        time.sleep(0.2)
    codes = sup.stop()
    bad = {k: v for k, v in codes.items() if v not in (0, -signal.SIGINT, None)}
    for label, code in bad.items():
        logger.warning("%s exited with %s", label, code)
    return 0 if not sup.deaths else 1


if __name__ == "__main__":
    sys.exit(main())
