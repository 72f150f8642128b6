"""Per-node and per-robot footprint of the lab mission (issue 14): CPU % of one core and RSS.

Runs the §VII lab mission (``ros2_ws/src/dhc_bringup/config/lab_fake_team.yaml``, 2 robots,
recording on) through ``dhc-mission`` and samples ``/proc/<pid>/stat`` (utime + stime)
and ``/proc/<pid>/status`` (VmRSS) of every process below it once per
:data:`SAMPLE_PERIOD_S`. A process is named by its ROS command line (``__ns:=/r1``,
``__node:=navigator``; a composed robot's process is ``/r1/robot_container``).

For each process it reports

* ``cpu_percent`` — CPU time over its whole observed life / that wall time, % of one core
  (start-up imports included);
* ``cpu_percent_mission`` — the same from the moment ``dhc-mission`` logs its ``mission``
  phase (every node started) to the last sample: the steady cost while the robots drive,
  wait and observe;
* ``cpu_percent_steady`` — the same from :data:`STEADY_AFTER_S` after the mission phase
  began (imports and set-up done) to the last sample;
* ``rss_mb_peak`` and ``rss_mb_mean`` — resident set size, MB (10^6 bytes).

Per robot the figures of its processes are summed (the fake world and the bag recorder are
team processes and not counted in any robot). The machine's load average is reported at the
start, the end and as the mean of ``os.getloadavg()[0]`` over the samples: the machine is
shared, so the figures are only comparable within one run.

Missions get ``--time-limit 600`` (a loaded machine stretches the set-up to minutes).
``bench_footprint_idle_robot`` starts one robot and the fake world (no mission) in both
modes and samples it idle, drivers active, for :data:`IDLE_SAMPLE_S`.

``bench_footprint_lab`` runs the mission twice in one run, process-per-node and with
``composition: robot``, and compares the per-robot figures (target: composed <= 0.5x
CPU and RSS; per-robot CPU <= 20 % of a core in fake mode).

CLI (one mission, for before/after tables)::

    python bench/bench_footprint.py --composition node --out /tmp/footprint.json
"""
import argparse
import json
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))
sys.path.insert(0, str(ROOT / "tests"))            # domain_lease

#: Period of the /proc samples, s.
SAMPLE_PERIOD_S = 1.0
#: The steady window starts this long after the mission phase began, s.
STEADY_AFTER_S = 30.0
TEAM_FILE = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "config" / "lab_fake_team.yaml"
_CLK_TCK = os.sysconf("SC_CLK_TCK")
_PAGE = os.sysconf("SC_PAGE_SIZE")


def _children_map():
    """{ppid: [pid, ...]} of every process on the machine (one pass over /proc)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rindex(b")") + 2:].split()
        out.setdefault(int(fields[1]), []).append(int(entry))
    return out


def descendants(pid):
    """Every descendant pid of ``pid``."""
    children = _children_map()
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for c in children.get(p, ()):
            out.append(c)
            todo.append(c)
    return out


def read_proc(pid):
    """(cpu seconds user+system, rss bytes) of ``pid``, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
        with open(f"/proc/{pid}/statm", "rb") as f:
            rss_pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    fields = stat[stat.rindex(b")") + 2:].split()
    # fields[0] is field 3 (state): utime is field 14, stime field 15
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK, rss_pages * _PAGE


def process_label(pid):
    """``/r1/navigator`` for a ROS node process (from its ``__ns``/``__node`` remaps), else None."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().decode(errors="replace").split("\0")
    except OSError:
        return None
    ns = node = None
    for a in argv:
        if a.startswith("__ns:="):
            ns = a[len("__ns:="):]
        elif a.startswith("__node:="):
            node = a[len("__node:="):]
    if node is None and ns is not None and any(a.endswith("/robot_container") for a in argv[:2]):
        node = "robot_container"                 # a composed robot: no __node remap
    if node is None:
        return None
    return f"{(ns or '/').rstrip('/')}/{node}"


class Sampler(threading.Thread):
    """Samples the CPU time and RSS of every ROS node process below ``root_pid``."""

    def __init__(self, root_pid, period_s=SAMPLE_PERIOD_S):
        super().__init__(daemon=True, name="footprint-sampler")
        self.root_pid = root_pid
        self.period_s = period_s
        self.samples = {}          # label -> list of (t, cpu_s, rss_bytes)
        self.loads = []
        self.mission_t = None      # monotonic time of the 'mission' phase
        self._halt = threading.Event()

    def run(self):
        labels = {}
        while not self._halt.is_set():
            t = time.monotonic()
            for pid in descendants(self.root_pid):
                if pid not in labels:
                    labels[pid] = process_label(pid)
                label = labels[pid]
                if label is None:
                    continue
                r = read_proc(pid)
                if r is not None:
                    self.samples.setdefault(label, []).append((t, r[0], r[1]))
            self.loads.append(os.getloadavg()[0])
            self._halt.wait(self.period_s)

    def stop(self):
        self._halt.set()
        self.join(timeout=10.0)

    def table(self):
        """{label: {cpu_percent, cpu_percent_mission, rss_mb_peak, rss_mb_mean}}."""
        out = {}
        for label, s in sorted(self.samples.items()):
            if len(s) < 2:
                continue
            (t0, c0, _), (t1, c1, _) = s[0], s[-1]
            row = {"cpu_percent": 100.0 * (c1 - c0) / max(t1 - t0, 1e-9),
                   "rss_mb_peak": max(x[2] for x in s) / 1e6,
                   "rss_mb_mean": sum(x[2] for x in s) / len(s) / 1e6,
                   "samples": len(s)}
            m = [x for x in s if self.mission_t is not None and x[0] >= self.mission_t]
            if len(m) >= 2:
                row["cpu_percent_mission"] = 100.0 * (m[-1][1] - m[0][1]) / max(m[-1][0] - m[0][0], 1e-9)
            st = [x for x in m if x[0] >= self.mission_t + STEADY_AFTER_S]
            if len(st) >= 2:
                row["cpu_percent_steady"] = 100.0 * (st[-1][1] - st[0][1]) / max(st[-1][0] - st[0][0], 1e-9)
            out[label] = row
        return out


def per_robot(table, robots):
    """Sum of the node rows of each robot (``/r1/...``)."""
    out = {}
    for r in robots:
        rows = [v for k, v in table.items() if k.startswith(f"/{r}/")]
        out[r] = {"processes": len(rows),
                  "cpu_percent": sum(v["cpu_percent"] for v in rows),
                  "cpu_percent_mission": sum(v.get("cpu_percent_mission", 0.0) for v in rows),
                  "cpu_percent_steady": sum(v.get("cpu_percent_steady", 0.0) for v in rows),
                  "rss_mb_peak": sum(v["rss_mb_peak"] for v in rows),
                  "rss_mb_mean": sum(v["rss_mb_mean"] for v in rows)}
    return out


def run_lab_mission(composition="node", record=True, time_limit_s=600.0, env_extra=None, keep_dir=None,
                    team_file=TEAM_FILE, mission_args=()):
    """One mission of ``team_file`` (default: the lab team), sampled; returns a dict (table,
    per robot, load, mission summary). Relative paths of the team file (parameter files,
    scenario) are made absolute; ``mission_args`` are added to ``dhc-mission``'s command
    line (e.g. ``("--kill", "r3@busy")``)."""
    import yaml
    from rosutil import node_executable
    from domain_lease import DomainLease
    team_file = pathlib.Path(team_file)
    tmp = pathlib.Path(keep_dir) if keep_dir else pathlib.Path(tempfile.mkdtemp(prefix="dhc-bench-footprint-"))
    tmp.mkdir(parents=True, exist_ok=True)
    doc = yaml.safe_load(team_file.read_text())
    doc["parameters"] = [p if pathlib.Path(p).is_absolute() or not (team_file.parent / p).exists()
                         else str(team_file.parent / p) for p in doc.get("parameters", [])]
    for key in ("scenario", "bundle"):
        if doc.get(key) and not pathlib.Path(doc[key]).is_absolute() and (team_file.parent / doc[key]).exists():
            doc[key] = str(team_file.parent / doc[key])
    doc["record"] = bool(record)
    if composition != "node":
        doc["composition"] = composition
    team = tmp / "team.yaml"
    team.write_text(yaml.safe_dump(doc))
    lease = DomainLease()
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               **(env_extra or {}))
    load0 = os.getloadavg()
    t0 = time.monotonic()
    log = open(tmp / "mission.log", "w", buffering=1)       # line-buffered: followable
    try:
        proc = subprocess.Popen([str(node_executable("dhc_bringup", "dhc-mission")), "--team", str(team),
                                 "--run-dir", str(tmp / "run"), "--time-limit", str(time_limit_s),
                                 *mission_args],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        sampler = Sampler(proc.pid)
        sampler.start()
        for line in proc.stdout:
            log.write(line)
            if sampler.mission_t is None and re.search(r"phase mission ", line):
                sampler.mission_t = time.monotonic()
        code = proc.wait(timeout=time_limit_s + 60)
        sampler.stop()
    finally:
        log.close()
        lease.release()
    wall = time.monotonic() - t0
    summary = json.loads((tmp / "run" / "summary.json").read_text())
    table = sampler.table()
    robots = [r["name"] for r in doc["robots"]]
    return {"composition": composition, "exit_code": code, "wall_s": wall,
            "mission_time_s": summary.get("mission_time_s"), "mean_error_m": summary.get("mean_error_m"),
            "completed": summary.get("completed"), "summary": summary,
            "load_average_start": list(load0), "load_average_end": list(os.getloadavg()),
            "load_average_1min_mean": sum(sampler.loads) / max(len(sampler.loads), 1),
            "nodes": table, "robots": per_robot(table, robots), "run_dir": str(tmp)}


def format_table(res):
    """The per-node table as text."""
    lines = [f"composition={res['composition']} exit={res['exit_code']} wall={res['wall_s']:.0f}s "
             f"mission={res['mission_time_s']} s load avg start={res['load_average_start'][0]:.2f} "
             f"mean={res['load_average_1min_mean']:.2f} end={res['load_average_end'][0]:.2f}",
             f"{'process':32} {'CPU % life':>10} {'CPU % mission':>13} {'CPU % steady':>12} "
             f"{'RSS MB peak':>11} {'RSS MB mean':>11}"]
    nan = float("nan")
    for k, v in res["nodes"].items():
        lines.append(f"{k:32} {v['cpu_percent']:10.1f} {v.get('cpu_percent_mission', nan):13.1f} "
                     f"{v.get('cpu_percent_steady', nan):12.1f} {v['rss_mb_peak']:11.1f} {v['rss_mb_mean']:11.1f}")
    for r, v in res["robots"].items():
        lines.append(f"{'robot ' + r + ' (' + str(v['processes']) + ' procs)':32} {v['cpu_percent']:10.1f} "
                     f"{v['cpu_percent_mission']:13.1f} {v['cpu_percent_steady']:12.1f} {v['rss_mb_peak']:11.1f} "
                     f"{v['rss_mb_mean']:11.1f}")
    return "\n".join(lines)


def _robot_mean(res, key):
    vals = [v[key] for v in res["robots"].values()]
    return sum(vals) / len(vals)


def bench_footprint_lab():
    """Lab mission: per-node/per-robot CPU and RSS, process-per-node vs composed robots."""
    runs = {c: run_lab_mission(c) for c in ("node", "robot")}
    node, comp = runs["node"], runs["robot"]
    for r in runs.values():
        print(format_table(r), file=sys.stderr)
    measured = {"composed_cpu_percent_mission_per_robot": _robot_mean(comp, "cpu_percent_mission"),
                "composed_cpu_percent_steady_per_robot": _robot_mean(comp, "cpu_percent_steady"),
                "composed_cpu_percent_life_per_robot": _robot_mean(comp, "cpu_percent"),
                "composed_rss_mb_mean_per_robot": _robot_mean(comp, "rss_mb_mean"),
                "composed_exit_code": comp["exit_code"], "composed_wall_s": comp["wall_s"],
                "composed_load_average_1min_mean": comp["load_average_1min_mean"]}
    baseline = {"process_cpu_percent_mission_per_robot": _robot_mean(node, "cpu_percent_mission"),
                "process_cpu_percent_steady_per_robot": _robot_mean(node, "cpu_percent_steady"),
                "process_cpu_percent_life_per_robot": _robot_mean(node, "cpu_percent"),
                "process_rss_mb_mean_per_robot": _robot_mean(node, "rss_mb_mean"),
                "process_exit_code": node["exit_code"], "process_wall_s": node["wall_s"],
                "process_load_average_1min_mean": node["load_average_1min_mean"]}
    cpu_ratio = measured["composed_cpu_percent_mission_per_robot"] / max(
        baseline["process_cpu_percent_mission_per_robot"], 1e-9)
    rss_ratio = measured["composed_rss_mb_mean_per_robot"] / max(baseline["process_rss_mb_mean_per_robot"], 1e-9)
    measured.update(cpu_ratio_composed_vs_process=cpu_ratio, rss_ratio_composed_vs_process=rss_ratio)
    return {
        "measured": measured,
        "baseline": baseline,
        "ratio": cpu_ratio,
        "ratio_meaning": "composed / process-per-node per-robot CPU during the mission phase (<= 0.5 wanted); "
                         "the RSS ratio is measured.rss_ratio_composed_vs_process",
        "target": "composed per-robot CPU and RSS <= 0.5x process-per-node; per-robot CPU <= 20 % of a core "
                  "(steady window)",
        "met": (node["exit_code"] == 0 and comp["exit_code"] == 0 and cpu_ratio <= 0.5 and rss_ratio <= 0.5
                and measured["composed_cpu_percent_steady_per_robot"] <= 20.0),
        "runs": {c: {k: v for k, v in r.items() if k != "run_dir"} for c, r in runs.items()},
    }


#: Seconds an idle robot is sampled for, once its drivers are active.
IDLE_SAMPLE_S = 40.0


def run_idle_robot(composition, bundle, sample_s=IDLE_SAMPLE_S, start_timeout_s=300.0):
    """One robot (r1 of the lab team) and the fake world, started with the launcher's
    :class:`Supervisor` and left idle (no mission: nothing assigns a task) once the
    lifecycle manager has both drivers active; returns {process: row} over ``sample_s``."""
    import yaml
    from dhc_bringup import team as team_mod
    from dhc_bringup.launcher import Supervisor
    from domain_lease import DomainLease
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f"dhc-bench-idle-{composition}-"))
    src = yaml.safe_load(TEAM_FILE.read_text())
    doc = {"name": "idle", "bundle": str(bundle), "use_fake_hardware": True, "lifecycle_manager": True,
           "composition": composition, "parameters": [str(TEAM_FILE.parent / p) for p in src["parameters"]],
           "robots": [src["robots"][0]]}
    (tmp / "team.yaml").write_text(yaml.safe_dump(doc))
    team = team_mod.load_team(tmp / "team.yaml")
    lease = DomainLease()
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    run = tmp / "run"
    sup = Supervisor(team_mod.node_specs(team, bundle, run), run, env=env, composition=composition)
    load0 = os.getloadavg()
    try:
        sup.start()
        log = run / "logs" / ("r1__robot_container.log" if composition == "robot" else "r1__lifecycle_manager.log")
        deadline = time.monotonic() + start_timeout_s
        while "servo_driver: active" not in (log.read_text(errors="replace") if log.exists() else ""):
            if time.monotonic() > deadline or not sup.alive("/r1"):
                raise RuntimeError(f"r1 did not come up within {start_timeout_s:.0f} s (see {log})")
            time.sleep(0.5)
        samples = {}
        t_end = time.monotonic() + sample_s
        while True:
            t = time.monotonic()
            for n in sup.nodes:
                r = read_proc(n.process.pid)
                if r is not None:
                    samples.setdefault(n.label, []).append((t, r[0], r[1]))
            if t >= t_end:
                break
            time.sleep(SAMPLE_PERIOD_S)
        deaths = list(sup.deaths)
    finally:
        sup.stop(grace_s=10.0)
        lease.release()
    out = {}
    for label, s in samples.items():
        (t0, c0, _), (t1, c1, _) = s[0], s[-1]
        out[label] = {"cpu_percent": 100.0 * (c1 - c0) / max(t1 - t0, 1e-9),
                      "rss_mb_mean": sum(x[2] for x in s) / len(s) / 1e6, "rss_mb_peak": max(x[2] for x in s) / 1e6}
    robot = [v for k, v in out.items() if k.startswith("/r1/")]
    return {"nodes": out, "deaths": deaths, "load_average_start": list(load0), "load_average_end": list(os.getloadavg()),
            "robot_cpu_percent": sum(v["cpu_percent"] for v in robot),
            "robot_rss_mb_mean": sum(v["rss_mb_mean"] for v in robot), "robot_processes": len(robot)}


def bench_footprint_idle_robot():
    """One idle robot on fake hardware (drivers active, no task): process-per-node vs composed,
    per-robot CPU and RSS. Not a mission (the lab mission is bench_footprint_lab)."""
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    bundle = pathlib.Path(tempfile.mkdtemp(prefix="dhc-bench-idle-bundle-")) / "lab"
    build_bundle(load_scenario("vii-lab"), bundle, workers=1, progress=False)
    runs = {c: run_idle_robot(c, bundle) for c in ("node", "robot")}
    node, comp = runs["node"], runs["robot"]
    cpu_ratio = comp["robot_cpu_percent"] / max(node["robot_cpu_percent"], 1e-9)
    rss_ratio = comp["robot_rss_mb_mean"] / max(node["robot_rss_mb_mean"], 1e-9)
    return {
        "measured": {"composed_robot_cpu_percent": comp["robot_cpu_percent"],
                     "composed_robot_rss_mb_mean": comp["robot_rss_mb_mean"],
                     "cpu_ratio_composed_vs_process": cpu_ratio, "rss_ratio_composed_vs_process": rss_ratio,
                     "composed_load_average_end_1min": comp["load_average_end"][0]},
        "baseline": {"process_robot_cpu_percent": node["robot_cpu_percent"],
                     "process_robot_rss_mb_mean": node["robot_rss_mb_mean"],
                     "process_robot_processes": node["robot_processes"],
                     "process_load_average_end_1min": node["load_average_end"][0]},
        "ratio": cpu_ratio,
        "ratio_meaning": "composed / process-per-node CPU of one idle robot (<= 0.5 wanted); RSS ratio in measured",
        "target": "composed per-robot CPU and RSS <= 0.5x process-per-node (idle robot, drivers active)",
        "met": cpu_ratio <= 0.5 and rss_ratio <= 0.5 and not node["deaths"] and not comp["deaths"],
        "runs": runs,
    }


#: Team sizes of the live-team scan (composed robots, fake hardware, random layouts).
LIVE_TEAM_SIZES = (2, 4, 6, 8)
#: Balls of each live-team layout: the detector tells balls apart by colour, and it knows 8.
LIVE_TEAM_BALLS = 8
#: Room of the live-team layouts [m] (issue 14: at least 6 x 6 m).
LIVE_TEAM_ROOM_M = (6.0, 6.0)


def live_team_run(n_robots, seed=3, time_limit_s=900.0, kill=None):
    """One mission of ``n_robots`` composed robots on a random 6 x 6 m layout of
    :data:`LIVE_TEAM_BALLS` balls in 8 one-ball clusters (``dhc-plan scenario random``);
    returns the mission's figures (exit code, wall and mission time, clusters and who sensed
    them, mean error, largest NEES, per-robot and fake-world CPU). ``kill`` is a
    ``dhc-mission --kill`` argument (``"r3@busy"``: kill r3 while it is busy on a cluster)."""
    out = pathlib.Path(tempfile.mkdtemp(prefix=f"dhc-bench-live-{n_robots}r-"))
    subprocess.run(["dhc-plan", "scenario", "random",
                    "--robots", str(n_robots), "--landmarks", str(LIVE_TEAM_BALLS), "--clusters", "8",
                    "--room", *(str(v) for v in LIVE_TEAM_ROOM_M), "--seed", str(seed), "-o", str(out / "layout")],
                   check=True, capture_output=True, text=True)
    res = run_lab_mission("robot", record=False, time_limit_s=time_limit_s, team_file=out / "layout" / "team.yaml",
                          keep_dir=out / "mission", mission_args=("--kill", kill) if kill else ())
    summary = res["summary"]
    clusters = summary.get("clusters", [])
    nees = [lm.get("nees") for lm in summary.get("landmarks", []) if lm.get("nees") is not None]
    robots = res["robots"]
    world = res["nodes"].get("/fake_world", {})
    return {"robots": n_robots, "exit_code": res["exit_code"], "completed": res["completed"],
            "reason": summary.get("reason"), "wall_s": res["wall_s"], "mission_time_s": res["mission_time_s"],
            "clusters": len(clusters),
            "clusters_sensed_once": sum(1 for c in clusters if len(c.get("sensed_by", [])) == 1),
            "mean_error_m": res["mean_error_m"], "max_nees": max(nees) if nees else None,
            "nees_999_quantile": summary.get("nees_999_quantile_3dof"),
            "robot_cpu_percent_mission_mean": _robot_mean(res, "cpu_percent_mission") if robots else None,
            "robot_cpu_percent_mission_max": max(v["cpu_percent_mission"] for v in robots.values()) if robots else None,
            "fake_world_cpu_percent_mission": world.get("cpu_percent_mission"),
            "killed_robots": summary.get("killed_robots", []), "kills": summary.get("kills", []),
            "sensed_by": {str(c.get("id")): c.get("sensed_by", []) for c in clusters},
            "load_average_1min_mean": res["load_average_1min_mean"], "run_dir": str(out)}


def _team_completed(run):
    """Whether a :func:`live_team_run` completed (exit 0) with every cluster sensed once."""
    return run["exit_code"] == 0 and run["completed"] and run["clusters_sensed_once"] == run["clusters"]


def bench_footprint_live_team():
    """The largest team of composed robots this machine completes live (wall clock, fake
    hardware): 2, 4, 6, then 8 robots on random 6 x 6 m layouts of 8 balls in 8 clusters,
    stopping at the first team that does not complete with every cluster sensed once."""
    runs = []
    for n in LIVE_TEAM_SIZES:
        r = live_team_run(n)
        runs.append(r)
        print(json.dumps(r), file=sys.stderr)
        if not _team_completed(r):
            break
    largest = max((r["robots"] for r in runs if _team_completed(r)), default=0)
    return {
        "measured": {"largest_team_completed": largest,
                     "runs": [{k: v for k, v in r.items() if k != "run_dir"} for r in runs]},
        "target": "the 8-robot live team completes (issue 14; here with 8 balls, the detector's colours, "
                  "not the issue's 24 landmarks)",
        "met": largest >= 8,
    }


#: The robot that ``bench_footprint_live_team_kill`` kills, and when: s after the first
#: auction round. (``ROBOT@busy`` waits for more clusters left than live robots, which 8
#: one-ball clusters for 8 robots never give; at 5 s every robot holds its first cluster,
#: in transit to it or busy on it.)
LIVE_TEAM_KILL = ("r3", 5.0)

_TASK_LINE = re.compile(r"auction_coordinator\]: task \d+: (transit|busy) cluster (\d+)")


def held_cluster(run_dir, robot):
    """The cluster ``robot`` last held (``task N: transit|busy cluster K`` in its logs under
    ``run_dir``/mission/run/logs), or -1. The kill record's ``cluster`` is the auction's
    ``current``, which is -1 while the robot is in transit to its cluster."""
    held = -1
    for log in sorted(pathlib.Path(run_dir, "mission", "run", "logs").glob(f"{robot}__*.log")):
        for m in _TASK_LINE.finditer(log.read_text(errors="replace")):
            held = int(m.group(2))
    return held


def bench_footprint_live_team_kill():
    """The 8-robot live team (as :func:`bench_footprint_live_team`) with one robot killed
    mid-mission while it holds its first cluster (``dhc-mission --kill r3@5``): the mission
    must still complete with every cluster, the killed robot's one included, sensed exactly
    once, by a live robot."""
    robot, after_s = LIVE_TEAM_KILL
    r = live_team_run(8, kill=f"{robot}@{after_s:g}")
    print(json.dumps(r), file=sys.stderr)
    kill = (r["kills"] or [{}])[0]
    cluster = held_cluster(r["run_dir"], robot)
    taken_over_by = r["sensed_by"].get(str(cluster), []) if cluster >= 0 else []
    met = (_team_completed(r) and r["killed_robots"] == [robot] and kill.get("mode") in ("transit", "busy")
           and len(taken_over_by) == 1 and robot not in taken_over_by)
    return {
        "measured": {**{k: v for k, v in r.items() if k != "run_dir"},
                     "killed_robot_held_cluster": cluster, "held_cluster_sensed_by": taken_over_by},
        "target": f"8 composed robots live, {robot} killed {after_s:g} s after the first auction round while "
                  "it holds a cluster (transit or busy): the mission completes and every cluster, the killed "
                  "robot's included, is sensed exactly once by a live robot",
        "met": bool(met),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description="one sampled lab mission (per-node CPU and RSS)")
    p.add_argument("--composition", default="node", choices=("node", "robot"))
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--out", help="write the result as JSON here")
    p.add_argument("--keep-dir", help="run directory (default: a temporary one)")
    args = p.parse_args(argv)
    res = run_lab_mission(args.composition, record=not args.no_record, keep_dir=args.keep_dir)
    print(format_table(res))
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    return 0 if res["exit_code"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
