"""Keep the pan servo configured through reboots, brown-outs and adapter replugs.

:class:`PanServoSupervisor` owns a :class:`~dhc_hardware.servo.driver.PanServoDriver`
made by an injected ``open_driver`` callable (the factory; the supervisor never
opens a port itself), the way :class:`~dhc_hardware.create.driver.CreateDriver`
owns a transport factory. The ``servo_driver`` node calls :meth:`poll` from its
publishing timer and :meth:`set_goal` for every command:

* **reboot / brown-out**: the servo comes back with its RAM at the defaults and the
  torque off, and silently ignores goals. Detected by a Realtime Tick that does not
  advance with the host clock (every poll reads it with the motion state), after a
  poll that needed a retry or timed out (the servo was booting), and by a Torque
  Enable / Hardware Error read every ``health_check_period_s``; then the configuration is applied again
  and the last goal re-sent (:meth:`PanServoDriver.reapply`). A torque switched off by
  a hardware-error shutdown (overload, overheating...) is reported, not re-enabled:
  that needs a reboot by someone who looked at the rig.
* **adapter unplugged**: a TransportError closes the driver; ``open_driver`` is
  retried every ``reconnect_period_s``; once the port is back the servo is configured
  again (without switching the torque off when its EEPROM is right) and the last goal
  re-sent.
"""
import dataclasses
import logging
import time

from dhc_hardware.errors import HardwareConfigError, HardwareError, TransportError

logger = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class SupervisorStatus:
    """Snapshot of :class:`PanServoSupervisor`.

    ``state``: ``"ok"``, ``"disconnected"``, ``"not answering"`` (the last poll timed
    out: booting or unpowered), ``"hardware error"`` (shutdown latched, torque off).
    """

    connected: bool
    state: str
    reboots_detected: int
    reconnects: int
    last_reboot_recovery_s: float | None
    """From detecting a reboot to the configuration re-applied, s."""
    last_reconnect_s: float | None
    """From losing the port to the servo configured again, s."""
    hardware_error: int
    last_error: str | None
    driver: object = None
    """The driver's :class:`~dhc_hardware.servo.driver.DriverStatus` (None if closed)."""
    latency: object = None
    """The transport's :class:`~dhc_hardware.ftdi.LatencyResult`, if it has one."""


class PanServoSupervisor:
    """A pan servo kept configured (see the module doc).

    Parameters
    ----------
    open_driver : callable
        ``() -> PanServoDriver`` on a freshly opened port; raises TransportError (or
        OSError) while the port is absent.
    profile_velocity_rad_s : float, optional
        Passed to :meth:`PanServoDriver.configure`, rad/s.
    health_check_period_s : float
        Period of the Torque Enable / Hardware Error read, s.
    reconnect_period_s : float
        Period of the attempts to reopen a lost port, s.
    clock : callable
        Monotonic clock, s.
    """

    def __init__(self, open_driver, profile_velocity_rad_s=None, health_check_period_s=0.5,
                 reconnect_period_s=1.0, clock=time.monotonic):
        if not callable(open_driver):
            raise HardwareConfigError("open_driver: must be a zero-argument callable")
        for name, value in (("health_check_period_s", health_check_period_s),
                            ("reconnect_period_s", reconnect_period_s)):
            if not (isinstance(value, (int, float)) and value > 0):
                raise HardwareConfigError(f"{name}={value!r} must be a number > 0")
        self._open = open_driver
        self._profile = profile_velocity_rad_s
        self._health_period = float(health_check_period_s)
        self._reconnect_period = float(reconnect_period_s)
        self._clock = clock
        self.driver = None
        self._validator = None     # last driver, kept to validate goals while disconnected
        self._goal = None
        self._next_attempt = 0.0
        self._last_health = 0.0
        self._suspect = False
        self._lost_at = None
        self._state = "disconnected"
        self._hw_error = 0
        self._reboots = self._reconnects = 0
        self._reboot_recovery = self._reconnect_s = None
        self._last_error = None
        self._ever_connected = False

    # ------------------------------------------------------------------ connection
    def connect(self):
        """Open the port and configure the servo (re-sending the last goal).

        Raises HardwareError / OSError when that fails (the caller decides: the node
        fails its configure transition; :meth:`poll` retries later).
        """
        driver = self._open()
        try:
            driver.configure(self._profile)
            if self._goal is not None:
                driver.set_goal(self._goal)
        except BaseException:
            _close_quietly(driver)
            raise
        self.driver = self._validator = driver
        now = self._clock()
        if self._ever_connected:
            self._reconnects += 1
            if self._lost_at is not None:
                self._reconnect_s = now - self._lost_at
            logger.warning("servo: reconnected and configured again%s",
                           "" if self._reconnect_s is None else f" {self._reconnect_s:.3f} s after "
                           "the port was lost")
        self._ever_connected = True
        self._lost_at = None
        self._last_health = now
        self._suspect = False
        self._state, self._hw_error, self._last_error = "ok", 0, None
        return self

    def _drop(self, why):
        self._last_error = why
        logger.warning("servo: %s; reopening every %.1f s", why, self._reconnect_period)
        if self.driver is not None:
            _close_quietly(self.driver)
        self.driver = None
        self._state = "disconnected"
        now = self._clock()
        if self._lost_at is None:
            self._lost_at = now
        self._next_attempt = now

    # ------------------------------------------------------------------ API
    def set_goal(self, angle_rad):
        """Command the pan angle (rad); kept and re-sent after a reboot / reconnect.

        Returns True if sent now. Raises HardwareConfigError for a bad goal (nothing
        kept); a failed write is logged and returns False (the goal is kept).
        """
        if self._validator is None:
            raise HardwareConfigError("servo never configured: no goal limits yet")
        angle_rad = self._validator.validate_goal(angle_rad)
        self._goal = angle_rad
        if self.driver is None:
            return False
        try:
            self.driver.set_goal(angle_rad)
            return True
        except TransportError as exc:
            self._drop(f"port lost: {exc}")
        except HardwareError as exc:
            self._suspect = True
            self._last_error = f"goal not sent: {exc}"
            logger.warning("servo: %s", self._last_error)
        return False

    def goal(self):
        """float or None: the last accepted goal, rad."""
        return self._goal

    def poll(self):
        """One supervision step: read the motion state, detect a reboot, reconnect.

        Returns
        -------
        MotionState or None
            None while disconnected or when the servo did not answer.
        """
        now = self._clock()
        if self.driver is None:
            if self._ever_connected and now >= self._next_attempt:
                self._next_attempt = now + self._reconnect_period
                try:
                    self.connect()
                except (HardwareError, OSError) as exc:
                    self._last_error = f"reconnect failed: {exc}"
                    logger.debug("servo: %s", self._last_error)
                    return None
            else:
                return None
        driver = self.driver
        try:
            timeouts = driver.status().timeouts
            state = driver.motion_state()
            silent = driver.status().timeouts > timeouts  # answered only after a retry
            if state.tick_jump or silent or self._suspect \
                    or now - self._last_health >= self._health_period:
                self._check(driver, now, "realtime tick jumped" if state.tick_jump
                            else "the servo was silent" if silent else None)
            return state
        except TransportError as exc:
            self._drop(f"port lost: {exc}")
        except HardwareError as exc:  # timeouts / corrupted replies: booting, unpowered
            self._state, self._suspect = "not answering", True
            self._last_error = str(exc)
            logger.warning("servo: %s", exc)
        return None

    def _check(self, driver, now, hint):
        health = driver.check_health()
        self._last_health = now
        self._suspect = False
        self._hw_error = health.hardware_error
        if health.torque_enabled:
            self._state = "ok"
            return
        if health.hardware_error:
            if self._state != "hardware error":
                logger.error("servo: hardware error 0x%02X shut the torque off; a reboot is "
                             "needed (not done automatically)", health.hardware_error)
            self._state = "hardware error"
            return
        self._reboots += 1
        logger.warning("servo: torque found off%s: rebooted or browned out; configuring again",
                       f" ({hint})" if hint else "")
        driver.reapply()
        self._reboot_recovery = self._clock() - now
        self._state = "ok"

    def status(self):
        """Return a :class:`SupervisorStatus`."""
        drv = self.driver
        latency = getattr(getattr(drv, "transport", None), "dhc_latency", None)
        return SupervisorStatus(drv is not None, self._state, self._reboots, self._reconnects,
                                self._reboot_recovery, self._reconnect_s, self._hw_error,
                                self._last_error, None if drv is None else drv.status(), latency)

    def close(self):
        """Close the driver (and its port). The supervisor can connect() again."""
        if self.driver is not None:
            _close_quietly(self.driver)
        self.driver = None
        self._state = "disconnected"


def _close_quietly(driver):
    try:
        driver.close()
    except Exception as exc:  # a vanished port may fail in any way while closing
        logger.debug("servo: close failed: %s", exc)
