"""A deadline for a whole process, with a hang that explains itself.

:class:`Watchdog` runs a daemon thread. If the process is still running at the deadline
it writes every thread's Python stack (``faulthandler``) to a file, calls ``on_timeout``
(e.g. write the report, kill the child processes), and ends the process with
``os._exit(exit_code)``. A hang that holds the GIL would stop that thread too, so the
C-level ``faulthandler.dump_traceback_later`` is armed as a backstop ``backstop_s`` later:
it dumps the stacks again and exits with status 1 without needing the interpreter.
"""
import faulthandler
import logging
import os
import pathlib
import sys
import threading
import time

logger = logging.getLogger("dhc_watchdog")


class Watchdog:
    """Ends the process at ``deadline`` (``time.monotonic()`` seconds) unless cancelled.

    Parameters
    ----------
    deadline : float
        Monotonic time, s.
    dump_path : path-like
        Where the stacks go (appended).
    on_timeout : callable(phase: str), optional
        Called once from the watchdog thread before the exit; its exceptions are logged.
    exit_code : int
        Exit status after a timeout.
    backstop_s : float
        The C-level dump and exit follow this long after the deadline.
    """

    def __init__(self, deadline, dump_path, on_timeout=None, exit_code=3, backstop_s=20.0):
        self.deadline = float(deadline)
        self.dump_path = pathlib.Path(dump_path)
        self.on_timeout = on_timeout
        self.exit_code = int(exit_code)
        self.backstop_s = float(backstop_s)
        self.phase = "start"
        self.fired = False
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="watchdog", daemon=True)
        self._backstop = None

    def start(self):
        """Arm the watchdog (and the C-level backstop); returns self."""
        self.dump_path.parent.mkdir(parents=True, exist_ok=True)
        self._backstop = open(self.dump_path, "a")
        delay = max(self.deadline - time.monotonic(), 0.0) + self.backstop_s
        faulthandler.dump_traceback_later(delay, repeat=False, file=self._backstop, exit=True)
        self._thread.start()
        return self

    def enter(self, phase):
        """Record the phase the process is in (named in the dump and the report)."""
        self.phase = str(phase)
        logger.debug("phase %s", phase)

    def remaining(self):
        """Seconds left until the deadline (may be negative)."""
        return self.deadline - time.monotonic()

    def cancel(self):
        """Disarm (the process finished in time)."""
        self._cancel.set()
        faulthandler.cancel_dump_traceback_later()
        if self._backstop is not None:
            self._backstop.close()
            self._backstop = None

    def _run(self):
        while not self._cancel.wait(min(max(self.remaining(), 0.0), 1.0)):
            if self.remaining() > 0:
                continue
            self.fired = True
            phase = self.phase
            try:
                with open(self.dump_path, "a") as fh:
                    fh.write(f"watchdog: deadline passed in phase {phase!r} (pid {os.getpid()}); "
                             "stacks of every thread:\n")
                    fh.flush()
                    faulthandler.dump_traceback(file=fh, all_threads=True)
            except OSError:
                faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
            logger.error("deadline passed in phase %r; stacks written to %s", phase, self.dump_path)
            if self.on_timeout is not None:
                try:
                    self.on_timeout(phase)
                except Exception:  # the exit below must happen whatever the report does
                    logger.exception("watchdog report failed")
            logging.shutdown()
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(self.exit_code)
