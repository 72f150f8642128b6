"""``dhc-mission``: run a whole team mission headless and report the result.

Phases, all inside ``--time-limit`` (the whole run, set-up and teardown included):

1. ``setup``: read the team file, build the policy bundle from its scenario into
   ``RUN_DIR/bundle`` (or use the team's prebuilt bundle), check that the robots' starts
   fit the layout, fit the fake cameras' bias model (fake hardware);
2. ``start``: start every node of every robot (and the fake world) with :class:`Supervisor`;
3. ``mission``: watch the robots (:class:`~dhc_bringup.mission_monitor.MissionMonitor`)
   until every cluster is sensed and every live robot is done (or the time left is only
   the teardown reserve, or no robot is alive, or SIGINT/SIGTERM);
4. ``teardown``: stop every process (SIGINT, SIGTERM, SIGKILL; bounded);
5. ``report``: compare the final estimates with the ground truth (``RUN_DIR/world_truth.json``,
   written by the fake world or supplied for real runs), write ``RUN_DIR/summary.json``
   (see :mod:`dhc_bringup.mission_report`), print the table, draw the figures;
6. ``ros_shutdown``: stop the monitor; the process then ends with ``os._exit`` without
   destroying its DDS participant (see ``dhc_ros_util.run_node``).

``summary.json`` is always written, with ``completed: false`` and the ``reason`` when the
mission did not complete. A watchdog (:mod:`dhc_bringup.watchdog`) ends the process at the
time limit whatever hangs: it writes every thread's stack to ``RUN_DIR/watchdog-stacks.txt``,
writes the summary, kills every node process and exits with status 3.

Exit status: 0 the mission completed (every cluster sensed, every live robot done, no
node died unexpectedly); 1 it ran but did not complete (time limit, every robot dead, a
node died, interrupted); 2 invalid input (team file, scenario, bundle, layout, missing
executable), nothing was started; 3 a phase hung past the time limit (watchdog).
"""
import argparse
import json
import logging
import os
import pathlib
import signal
import sys
import threading
import time

from . import team as team_mod
from .launcher import LaunchError, Supervisor
from .mission_report import format_table
from .mission_setup import check_team_layout, ensure_bundle, ensure_fake_bias

logger = logging.getLogger("dhc_mission")

EXIT_COMPLETED, EXIT_INCOMPLETE, EXIT_INVALID, EXIT_HUNG = 0, 1, 2, 3


def teardown_reserve(time_limit_s):
    """Seconds of the time limit kept for teardown and report (10-45 s, 20 % of the limit)."""
    return min(45.0, max(10.0, 0.2 * float(time_limit_s)))


class MissionRun:
    """One ``dhc-mission`` run (module docstring); :meth:`run` returns ``(exit status, summary)``.

    Parameters
    ----------
    team_path, run_dir : path-like
    time_limit_s : float
        Bound of the whole run, s.
    kill : tuple (robot, seconds or "busy"), optional
        Kill every process of ``robot`` this many seconds after the first auction round,
        or (``"busy"``) as soon as it is busy on a cluster while more clusters are left
        than robots are alive (failure experiments and tests).
    env : dict, optional
        Environment of the node processes.
    """

    def __init__(self, team_path, run_dir, time_limit_s=290.0, kill=None, env=None):
        self.t_start = time.monotonic()
        self.team_path = team_path
        self.run_dir = pathlib.Path(run_dir).resolve()
        self.time_limit_s = float(time_limit_s)
        self.kill = kill
        self.env = env
        self.deadline = self.t_start + self.time_limit_s
        self.team = self.bundle = self.sup = self.monitor = None
        self.node = self.executor = None
        self.killed = set()
        self.kills = []
        self.cpu = {}
        self.codes = {}
        self.phases = {}
        self.mission_end = None
        self.summary_written = threading.Event()
        self._summary_lock = threading.Lock()
        self.stop_requested = False
        self.watchdog = None

    # phases -----------------------------------------------------------------------------
    def _enter(self, phase):
        now = time.monotonic()
        self.phases[phase] = round(now - self.t_start, 2)
        if self.watchdog is not None:
            self.watchdog.enter(phase)
        logger.info("phase %s (%.1f s into the run, %.1f s left)", phase, now - self.t_start,
                    self.deadline - now)

    def run(self):
        from .watchdog import Watchdog
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.watchdog = Watchdog(self.deadline, self.run_dir / "watchdog-stacks.txt",
                                 on_timeout=self._on_watchdog, exit_code=EXIT_HUNG).start()
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            return self._run()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self.watchdog.cancel()

    def _run(self):
        from planner_core.errors import PlannerError
        self._enter("setup")
        try:
            specs = self._setup()
        except (team_mod.TeamFileError, LaunchError, PlannerError) as exc:
            logger.error("%s", exc)
            return EXIT_INVALID, self.write_summary(reason=f"invalid input: {exc}")
        self._enter("start")
        try:
            self.sup = Supervisor(specs, self.run_dir, env=self.env, composition=self.team.composition).start()
        except LaunchError as exc:
            logger.error("%s", exc)
            return EXIT_INVALID, self.write_summary(reason=f"invalid input: {exc}")
        try:
            self._start_monitor()
            self._enter("mission")
            completed, reason = self._watch()
        finally:
            self._enter("teardown")
            self._teardown()
        self._enter("report")
        unexpected = [d for d in self.sup.deaths if d[0].split("/")[1] not in self.killed]
        if completed and unexpected:
            reason = f"nodes died: {', '.join(label for label, _ in unexpected)}"
        ok = completed and not unexpected
        summary = self.write_summary(completed=ok, reason="" if ok else reason)
        if summary.get("landmarks"):
            self._figures(summary)
        print(format_table(summary))
        print(f"run directory: {self.run_dir}")
        self._enter("ros_shutdown")
        self._shutdown_ros()
        return (EXIT_COMPLETED if ok else EXIT_INCOMPLETE), summary

    def _setup(self):
        self.team = team_mod.load_team(self.team_path)
        if self.team.ros_domain_id is not None:
            os.environ["ROS_DOMAIN_ID"] = str(self.team.ros_domain_id)
        if self.team.use_fake_hardware:     # a fake team talks on this host only, unless told otherwise
            os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        if self.kill and self.kill[0] not in self.team.robot_names:
            raise team_mod.TeamFileError("--kill", f"no robot {self.kill[0]!r} in the team "
                                                   f"({', '.join(self.team.robot_names)})")
        bundle_path = ensure_bundle(self.team, self.run_dir)
        from planner_core.bundle import load_bundle
        self.bundle = load_bundle(bundle_path)
        check_team_layout(self.team, self.bundle)
        specs = team_mod.node_specs(self.team, bundle_path, self.run_dir)
        extra = ensure_fake_bias(specs, self.run_dir) if self.team.use_fake_hardware else {}
        if extra:
            specs = team_mod.node_specs(self.team, bundle_path, self.run_dir, extra=extra)
        return specs

    def _start_monitor(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from .mission_monitor import MissionMonitor
        # our own SIGINT/SIGTERM handlers end the mission phase; rclpy's would shut the
        # context down under the monitor
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("mission_monitor", namespace="/mission")
        self.monitor = MissionMonitor(self.node, self.team.robot_names, [c.id for c in self.bundle.clusters])
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _on_signal(self, signum, frame):
        self.stop_requested = True

    def _watch(self):
        """The mission phase; returns ``(completed, reason)``."""
        end_by = self.deadline - teardown_reserve(self.time_limit_s)
        names = self.team.robot_names
        while True:
            self.executor.spin_once(timeout_sec=0.1)
            self.sup.poll()
            now = time.monotonic()
            first = self.monitor.first_task_time
            live = {r for r in names if self.sup.alive(f"/{r}")}
            if self.kill and self.kill[0] not in self.killed and self._kill_due(first, now, live):
                logger.warning("killing every process of robot %s (failure experiment)", self.kill[0])
                with self.monitor.lock:
                    state = self.monitor.auction.get(self.kill[0])
                self.kills.append({"robot": self.kill[0], "after_first_round_s": round(now - (first or now), 2),
                                   "mode": state.mode if state else "", "cluster": int(state.current) if state else -1})
                self.sup.kill_namespace(f"/{self.kill[0]}")
                self.killed.add(self.kill[0])
                live.discard(self.kill[0])
            if self.stop_requested:
                return False, "interrupted (SIGINT/SIGTERM)"
            if not live:
                return False, "no robot is alive any more"
            if self.monitor.all_sensed() and live <= self.monitor.done_robots():
                return True, ""
            if now >= end_by:
                sensed = sorted(self.monitor.sensed)
                return False, (f"time limit: {self.time_limit_s:.0f} s (mission phase ended "
                               f"{teardown_reserve(self.time_limit_s):.0f} s before it for the teardown); "
                               f"sensed clusters {sensed}, done robots {sorted(self.monitor.done_robots())}")

    def _kill_due(self, first, now, live):
        robot, when = self.kill
        if when == "busy":
            with self.monitor.lock:
                state = self.monitor.auction.get(robot)
                left = len(self.monitor.cluster_ids - self.monitor.sensed)
            return state is not None and state.mode == "busy" and left > len(live)
        return first is not None and now - first >= when

    def _teardown(self):
        self.mission_end = time.monotonic()
        if self.executor is not None:
            t = time.monotonic() + 0.5            # estimates still in flight
            while time.monotonic() < t:
                self.executor.spin_once(timeout_sec=0.05)
        if self.sup is None:
            return
        self.cpu = self.sup.cpu_seconds()
        budget = max(self.deadline - time.monotonic() - 10.0, 3.0)   # keep 10 s for the report
        # up to 30 s for SIGINT: the recorder may take 25 s (close_timeout_s) to write the bag's metadata under load
        self.codes = self.sup.stop(grace_s=min(30.0, max(budget - 5.0, 1.0)))

    def _shutdown_ros(self):
        """Stop spinning the monitor. Its DDS entities are not destroyed: the process ends
        with ``os._exit`` (:func:`console_main`), see dhc_ros_util.run_node, step 4."""
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=2.0)

    # report -------------------------------------------------------------------------------
    def write_summary(self, completed=False, reason=""):
        """Build and write ``summary.json`` (once; later calls return the first); never raises."""
        with self._summary_lock:
            if self.summary_written.is_set():
                return self._summary
            try:
                summary = self._build_summary()
            except Exception as exc:  # the summary must be written whatever failed
                logger.exception("could not build the full summary")
                summary = {"landmarks": [], "clusters": [], "summary_error": repr(exc)}
            summary.update(completed=bool(completed), reason=str(reason),
                           phase=self.watchdog.phase if self.watchdog else "setup",
                           phases_started_s=dict(self.phases), time_limit_s=self.time_limit_s,
                           wall_time_s=round(time.monotonic() - self.t_start, 2))
            path = self.run_dir / "summary.json"
            tmp = path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(summary, indent=2) + "\n")
            os.replace(tmp, path)
            self._summary = summary
            self.summary_written.set()
            return summary

    def _build_summary(self):
        from .mission_report import summarize
        if self.monitor is None or self.bundle is None:
            return {"landmarks": [], "clusters": []}
        truth_path = self.run_dir / "world_truth.json"
        truth = json.loads(truth_path.read_text()) if truth_path.exists() else None
        if truth is None:
            logger.error("no ground truth at %s", truth_path)
        end = self.mission_end or time.monotonic()
        t0 = self.monitor.first_task_time or end
        summary = summarize(self.monitor, truth, self.bundle, end - t0, self.sup.deaths if self.sup else [])
        wall = max(end - self.t_start, 1e-9)
        summary["cpu_seconds_per_node"] = {k: round(v, 2) for k, v in sorted(self.cpu.items())}
        summary["cpu_percent_per_robot"] = {
            r: round(100.0 * sum(v for k, v in self.cpu.items() if k.startswith(f"/{r}/")) / wall, 1)
            for r in self.team.robot_names}
        summary["killed_robots"] = sorted(self.killed)
        summary["kills"] = list(self.kills)
        summary["exit_codes"] = dict(self.codes)
        summary["ground_truth"] = truth is not None
        return summary

    def _figures(self, summary):
        try:
            from .mission_plots import write_figures
            truth = json.loads((self.run_dir / "world_truth.json").read_text())
            write_figures(self.run_dir, self.monitor, truth, summary)
        except Exception:  # figures must never turn a completed mission into a failure
            logger.exception("could not write the figures")

    def _on_watchdog(self, phase):
        """Watchdog thread: report what we have and leave no process behind."""
        self.write_summary(reason=f"watchdog: phase {phase!r} did not finish within the time limit of "
                                  f"{self.time_limit_s:.0f} s; stacks in watchdog-stacks.txt")
        if self.sup is not None:
            for n in self.sup.nodes:
                try:
                    os.killpg(n.process.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass


def run_mission(team_path, run_dir, time_limit_s=290.0, kill=None, env=None):
    """Run one mission; returns ``(exit status, summary dict)`` (see the module docstring)."""
    return MissionRun(team_path, run_dir, time_limit_s, kill, env).run()


def parse_kill(text):
    """``(robot, seconds)`` of ``ROBOT@SECONDS``, ``(robot, "busy")`` of ``ROBOT@busy``.

    Raises
    ------
    ValueError
        For anything else.
    """
    robot, sep, when = str(text).partition("@")
    if robot and sep and when == "busy":
        return robot, "busy"
    try:
        value = float(when) if sep else float("nan")
    except ValueError:
        value = float("nan")
    if not robot or not (value >= 0.0):
        raise ValueError(f"--kill wants ROBOT@SECONDS or ROBOT@busy (e.g. r2@12), got {text!r}")
    return robot, value


def main(argv=None):
    p = argparse.ArgumentParser(prog="dhc-mission", description=__doc__.splitlines()[0],
                                epilog="exit status: 0 completed, 1 not completed, 2 invalid input, "
                                       "3 a phase hung past the time limit")
    p.add_argument("--team", required=True, help="team description YAML")
    p.add_argument("--run-dir", required=True, help="run directory (created)")
    p.add_argument("--time-limit", type=float, default=290.0,
                   help="bound of the whole run, set-up and teardown included [s] (default 290)")
    p.add_argument("--kill", metavar="ROBOT@SECONDS|ROBOT@busy",
                   help="kill a robot's processes this long after the mission starts, or as soon as "
                        "it is busy on a cluster while more clusters are left than robots")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[dhc-mission] %(levelname)s %(message)s")
    if not args.time_limit > 0:
        p.error(f"--time-limit must be > 0, got {args.time_limit}")
    try:
        kill = parse_kill(args.kill) if args.kill else None
    except ValueError as exc:
        p.error(str(exc))
    code, _ = run_mission(args.team, args.run_dir, args.time_limit, kill)
    return code


def console_main():
    """Console-script entry: ``main()``, then ``os._exit`` without destroying the monitor's
    DDS participant (a Fast DDS participant deletion can block for minutes while the whole
    team leaves; see dhc_ros_util.run_node, step 4)."""
    from dhc_ros_util import exit_without_dds_teardown
    try:
        code = main()
    except SystemExit as exc:           # argparse errors
        code = exc.code if isinstance(exc.code, int) else 2
    exit_without_dds_teardown(code)


if __name__ == "__main__":
    console_main()
