"""dhc_bringup.watchdog: a process that overruns its deadline explains itself and ends."""
import subprocess
import sys
import textwrap
import time


def run(code, timeout=60):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout)


def test_overrun_dumps_every_thread_reports_and_exits_3(tmp_path):
    dump, report = tmp_path / "stacks.txt", tmp_path / "report.txt"
    t0 = time.monotonic()
    proc = run(f"""
        import threading, time
        from dhc_bringup.watchdog import Watchdog
        w = Watchdog(time.monotonic() + 1.0, {str(dump)!r},
                     on_timeout=lambda phase: open({str(report)!r}, "w").write(phase))
        w.start()
        w.enter("teardown")
        threading.Thread(target=lambda: time.sleep(60), name="helper", daemon=True).start()
        def stuck_in_teardown():
            time.sleep(60)
        stuck_in_teardown()
    """)
    assert proc.returncode == 3
    assert time.monotonic() - t0 < 30
    text = dump.read_text()
    assert "deadline passed in phase 'teardown'" in text
    assert "stuck_in_teardown" in text and text.count("Thread 0x") >= 2    # every thread
    assert report.read_text() == "teardown"


def test_cancelled_watchdog_lets_the_process_finish(tmp_path):
    proc = run(f"""
        import time
        from dhc_bringup.watchdog import Watchdog
        w = Watchdog(time.monotonic() + 0.5, {str(tmp_path / 's.txt')!r}).start()
        w.cancel()
        time.sleep(1.5)
        print("finished")
    """)
    assert proc.returncode == 0 and "finished" in proc.stdout
    assert (tmp_path / "s.txt").read_text() == ""


def test_a_hang_holding_the_gil_still_ends_through_the_c_backstop(tmp_path):
    """A C call that never releases the GIL stops the watchdog thread; faulthandler's own
    timer still dumps the stacks and exits (status 1) backstop_s after the deadline."""
    proc = run(f"""
        import ctypes, time
        from dhc_bringup.watchdog import Watchdog
        Watchdog(time.monotonic() + 0.5, {str(tmp_path / 's.txt')!r}, backstop_s=1.0).start()
        ctypes.pythonapi.PyGILState_Ensure()
        libc = ctypes.CDLL(None)
        libc.sleep.argtypes = [ctypes.c_uint]
        ctypes.PyDLL(None).sleep(60)      # PyDLL: called with the GIL held
    """)
    assert proc.returncode == 1
    assert "Timeout" in (tmp_path / "s.txt").read_text()
