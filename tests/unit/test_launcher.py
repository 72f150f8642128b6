"""dhc_bringup.launcher.Supervisor: start, report a node that dies, stop cleanly."""
import os
import signal
import stat
import time

import pytest

from dhc_bringup import launcher
from dhc_bringup.team import NodeSpec


@pytest.fixture
def fake_executables(tmp_path, monkeypatch):
    """Executables standing in for nodes: one that exits with 3, one that waits for SIGINT."""
    # a test run started as a background job inherits SIGINT ignored, and a shell cannot
    # trap a signal ignored on entry; dhc-mission installs its own handler (so its nodes
    # start with the default action after exec), do the same here
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    crash = tmp_path / "crash"
    crash.write_text("#!/bin/sh\necho 'boom: cannot open /dev/ttyUSB0'\nexit 3\n")
    wait = tmp_path / "wait"
    wait.write_text("#!/bin/sh\ntrap 'echo got SIGINT; exit 0' INT\nwhile true; do sleep 0.05; done\n")
    stubborn = tmp_path / "stubborn"
    stubborn.write_text("#!/bin/sh\ntrap '' INT TERM\ntrap 'echo stacks dumped' USR1\necho ready\n"
                        "while true; do sleep 0.05; done\n")
    for p in (crash, wait, stubborn):
        p.chmod(p.stat().st_mode | stat.S_IEXEC)
    table = {"crash": crash, "wait": wait, "stubborn": stubborn}
    monkeypatch.setattr(launcher, "executable_path", lambda pkg, exe: table[exe])
    defaults = tmp_path / "defaults.yaml"
    defaults.write_text("/**:\n  ros__parameters:\n    x: 0\n")
    monkeypatch.setattr(launcher.launch_support, "node_config_file", lambda pkg, exe: defaults)
    yield table
    signal.signal(signal.SIGINT, previous)


def test_dead_node_is_reported_with_its_log(tmp_path, fake_executables, caplog):
    specs = [NodeSpec("p", "wait", "a", "/r1", {"x": 1}), NodeSpec("p", "crash", "b", "/r1", {})]
    sup = launcher.Supervisor(specs, tmp_path / "run").start()
    deadline = time.monotonic() + 5
    while not sup.deaths and time.monotonic() < deadline:
        sup.poll()
        time.sleep(0.05)
    assert sup.deaths == [("/r1/b", 3)]
    assert "boom" in caplog.text
    assert sup.alive() == ["/r1/a"]
    codes = sup.stop()
    assert codes == {"/r1/a": 0, "/r1/b": 3}
    assert "got SIGINT" in (tmp_path / "run" / "logs" / "r1__a.log").read_text()
    assert (tmp_path / "run" / "params" / "r1__a.yaml").read_text().startswith("/r1/a:")


def test_stop_escalates_to_sigkill(tmp_path, fake_executables):
    sup = launcher.Supervisor([NodeSpec("p", "stubborn", "s", "/r2", {})], tmp_path / "run").start()
    log = tmp_path / "run" / "logs" / "r2__s.log"
    deadline = time.monotonic() + 10
    while "ready" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.02)
    t0 = time.monotonic()
    codes = sup.stop(grace_s=0.5)
    assert codes["/r2/s"] == -signal.SIGKILL
    assert "stacks dumped" in log.read_text()     # SIGUSR1 before SIGKILL: a hang explains itself
    assert time.monotonic() - t0 < 8
    assert sup.deaths == []              # stopping is not dying


def test_kill_namespace_simulates_a_robot_failure(tmp_path, fake_executables):
    specs = [NodeSpec("p", "wait", "a", "/r1", {}), NodeSpec("p", "wait", "a", "/r2", {})]
    sup = launcher.Supervisor(specs, tmp_path / "run").start()
    time.sleep(0.2)
    sup.kill_namespace("/r2")
    deadline = time.monotonic() + 5
    while sup.alive("/r2") and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sup.alive() == ["/r1/a"]
    assert sup.deaths == [("/r2/a", -signal.SIGKILL)]
    sup.stop()


def test_missing_executable_starts_nothing(tmp_path, monkeypatch):
    def missing(pkg, exe):
        raise launcher.LaunchError(f"executable {exe!r} of package {pkg!r} not found")
    monkeypatch.setattr(launcher, "executable_path", missing)
    sup = launcher.Supervisor([NodeSpec("p", "x", "x", "/r1", {})], tmp_path / "run")
    with pytest.raises(launcher.LaunchError, match="not found"):
        sup.start()
    assert sup.nodes == []
