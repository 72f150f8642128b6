"""Dynamixel Protocol 2.0 pan servo: protocol, control table, driver, pty simulator.

Layers: :mod:`.protocol` (pure packet encode / decode) -> a transport injected into
:class:`.driver.PanServoDriver` (:func:`.transport.serial_transport` for hardware)
-> the driver -> :class:`.supervisor.PanServoSupervisor` (reboots, replugs).
:class:`.simulator.ServoSimulator` is the fake servo on a pty.
"""
from dhc_hardware.servo.control_table import (COUNTS_PER_REV, DEFAULT_ZERO_OFFSET_COUNTS,
                                              RAD_PER_COUNT, counts_to_radians, radians_to_counts)
from dhc_hardware.servo.driver import (DriverStatus, EepromCheck, HealthInfo, MotionState,
                                       PanServoDriver, PingInfo, ServoStatusError)
from dhc_hardware.servo.simulator import ServoSimulator, SimulatorCounters
from dhc_hardware.servo.supervisor import PanServoSupervisor, SupervisorStatus
from dhc_hardware.servo.transport import serial_transport

__all__ = [
    "COUNTS_PER_REV", "DEFAULT_ZERO_OFFSET_COUNTS", "RAD_PER_COUNT", "counts_to_radians",
    "radians_to_counts", "DriverStatus", "EepromCheck", "HealthInfo", "MotionState", "PanServoDriver",
    "PingInfo", "ServoStatusError", "ServoSimulator", "SimulatorCounters", "PanServoSupervisor",
    "SupervisorStatus", "serial_transport",
]
