"""Dynamixel X-series control table (XM430-W350 values) and unit conversions.

Addresses, sizes, access and initial values follow the ROBOTIS e-Manual page of the
XM430-W350 (Protocol 2.0 firmware). All multi-byte values are little-endian.

Position convention used by dhc
-------------------------------
4096 counts per revolution (0.088 degrees per count); counts increase counter-
clockwise seen from the front of the horn. With the servo mounted horn up, CCW from
above is a positive yaw in REP 103, so a positive pan angle turns the cameras left.

``angle_rad = (counts - zero_offset_counts) * 2 pi / 4096``. The default
``zero_offset_counts = 2048`` puts the pan zero (cameras looking along the robot's
x axis) at the middle of the absolute single-turn range 0..4095, i.e. the servo's
marked centre position. The +-180 degree pan range is then 0..4096 counts: it never
crosses a turn boundary, so the absolute encoder value the servo reports after a
power-up or reboot is the true pan angle without any multi-turn bookkeeping (only
exactly +180 degrees reads back as -180 degrees after a reboot). Mount the rig so
the cameras look forward at 2048 counts, or measure the count that does and pass it
as ``zero_offset_counts``.
"""
import dataclasses
import math
import types

COUNTS_PER_REV = 4096
RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV
"""Radians per position count (about 1.534e-3 rad = 0.0879 deg)."""
DEFAULT_ZERO_OFFSET_COUNTS = 2048
VELOCITY_UNIT_RPM = 0.229
"""Velocity unit of Present / Profile / Goal Velocity, rev/min."""
RAD_S_PER_VELOCITY_UNIT = VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0
EXTENDED_POSITION_LIMIT = 1_048_575
"""Goal Position range in extended position mode is +-this many counts (+-256 rev)."""
XM430_W350_NO_LOAD_SPEED_RAD_S = 46.0 * 2.0 * math.pi / 60.0
"""No-load speed 46 rev/min at 12 V (e-Manual), about 4.82 rad/s."""
XM430_W350_MODEL_NUMBER = 1020

# Operating Mode (11) values
MODE_CURRENT = 0
MODE_VELOCITY = 1
MODE_POSITION = 3
MODE_EXTENDED_POSITION = 4
MODE_CURRENT_BASED_POSITION = 5
MODE_PWM = 16

# Hardware Error Status (70) bits
DRIVE_MODE_REVERSE = 0x01
"""Drive Mode (10) bit 0: reverse mode, clockwise is the positive direction."""
DRIVE_MODE_TIME_BASED = 0x04
"""Drive Mode bit 2: time-based profile, Profile Velocity (112) is a duration in ms."""
DRIVE_MODE_TORQUE_ON_BY_GOAL = 0x08
"""Drive Mode bit 3 (firmware 46+): a goal write turns the torque on."""

HW_ERROR_INPUT_VOLTAGE = 0x01
HW_ERROR_OVERHEATING = 0x04
HW_ERROR_MOTOR_ENCODER = 0x08
HW_ERROR_ELECTRICAL_SHOCK = 0x10
HW_ERROR_OVERLOAD = 0x20


@dataclasses.dataclass(frozen=True)
class ControlItem:
    """One control-table item.

    Attributes
    ----------
    name : str
    address : int
    size : int
        Bytes (1, 2 or 4).
    writable : bool
        False for read-only items.
    eeprom : bool
        EEPROM area: writable only while Torque Enable (64) is 0.
    signed : bool
        Two's complement value.
    minimum, maximum : int
        Accepted range of a write (Data Range Error outside).
    initial : int
        Factory value (the simulator's power-up value).
    """

    name: str
    address: int
    size: int
    writable: bool
    eeprom: bool
    signed: bool
    minimum: int
    maximum: int
    initial: int

    def encode(self, value):
        """Little-endian bytes of ``value`` (int) for this item."""
        return int(value).to_bytes(self.size, "little", signed=self.signed)

    def decode(self, data):
        """Integer value of this item from its ``size`` little-endian bytes."""
        if len(data) != self.size:
            raise ValueError(f"{self.name} needs {self.size} bytes, got {len(data)}")
        return int.from_bytes(bytes(data), "little", signed=self.signed)


def _item(name, address, size, access, eeprom, initial, minimum=None, maximum=None, signed=False):
    if minimum is None:
        minimum = -(1 << (8 * size - 1)) if signed else 0
    if maximum is None:
        maximum = (1 << (8 * size - 1)) - 1 if signed else (1 << (8 * size)) - 1
    return ControlItem(name, address, size, access == "RW", eeprom, signed, minimum, maximum, initial)


ITEMS = (
    # EEPROM area
    _item("model_number", 0, 2, "R", True, XM430_W350_MODEL_NUMBER),
    _item("model_information", 2, 4, "R", True, 0),
    _item("firmware_version", 6, 1, "R", True, 38),
    _item("id", 7, 1, "RW", True, 1, 0, 252),
    _item("baud_rate", 8, 1, "RW", True, 1, 0, 7),
    _item("return_delay_time", 9, 1, "RW", True, 250, 0, 254),
    _item("drive_mode", 10, 1, "RW", True, 0, 0, 13),
    _item("operating_mode", 11, 1, "RW", True, MODE_POSITION, 0, 16),
    _item("secondary_id", 12, 1, "RW", True, 255, 0, 255),
    _item("protocol_type", 13, 1, "RW", True, 2, 1, 2),
    _item("homing_offset", 20, 4, "RW", True, 0, -1_044_479, 1_044_479, signed=True),
    _item("moving_threshold", 24, 4, "RW", True, 10, 0, 1023),
    _item("temperature_limit", 31, 1, "RW", True, 80, 0, 100),
    _item("max_voltage_limit", 32, 2, "RW", True, 160, 95, 160),
    _item("min_voltage_limit", 34, 2, "RW", True, 95, 95, 160),
    _item("pwm_limit", 36, 2, "RW", True, 885, 0, 885),
    _item("current_limit", 38, 2, "RW", True, 1193, 0, 1193),
    _item("acceleration_limit", 40, 4, "RW", True, 32767, 0, 32767),
    _item("velocity_limit", 44, 4, "RW", True, 350, 0, 1023),  # e-Manual; lower from FW v42
    _item("max_position_limit", 48, 4, "RW", True, 4095, 0, 4095),
    _item("min_position_limit", 52, 4, "RW", True, 0, 0, 4095),
    _item("shutdown", 63, 1, "RW", True, 52, 0, 255),
    # RAM area
    _item("torque_enable", 64, 1, "RW", False, 0, 0, 1),
    _item("led", 65, 1, "RW", False, 0, 0, 1),
    _item("status_return_level", 68, 1, "RW", False, 2, 0, 2),
    _item("registered_instruction", 69, 1, "R", False, 0),
    _item("hardware_error_status", 70, 1, "R", False, 0),
    _item("velocity_i_gain", 76, 2, "RW", False, 1920, 0, 16383),
    _item("velocity_p_gain", 78, 2, "RW", False, 100, 0, 16383),
    _item("position_d_gain", 80, 2, "RW", False, 0, 0, 16383),
    _item("position_i_gain", 82, 2, "RW", False, 0, 0, 16383),
    _item("position_p_gain", 84, 2, "RW", False, 800, 0, 16383),
    _item("feedforward_2nd_gain", 88, 2, "RW", False, 0, 0, 16383),
    _item("feedforward_1st_gain", 90, 2, "RW", False, 0, 0, 16383),
    _item("bus_watchdog", 98, 1, "RW", False, 0, 0, 127),
    _item("goal_pwm", 100, 2, "RW", False, 885, -885, 885, signed=True),
    _item("goal_current", 102, 2, "RW", False, 1193, -1193, 1193, signed=True),
    _item("goal_velocity", 104, 4, "RW", False, 0, -1023, 1023, signed=True),
    _item("profile_acceleration", 108, 4, "RW", False, 0, 0, 32767),
    _item("profile_velocity", 112, 4, "RW", False, 0, 0, 32767),
    _item("goal_position", 116, 4, "RW", False, 0, -EXTENDED_POSITION_LIMIT,
          EXTENDED_POSITION_LIMIT, signed=True),
    _item("realtime_tick", 120, 2, "R", False, 0),
    _item("moving", 122, 1, "R", False, 0),
    _item("moving_status", 123, 1, "R", False, 0),
    _item("present_pwm", 124, 2, "R", False, 0, signed=True),
    _item("present_current", 126, 2, "R", False, 0, signed=True),
    _item("present_velocity", 128, 4, "R", False, 0, signed=True),
    _item("present_position", 132, 4, "R", False, 0, signed=True),
    _item("velocity_trajectory", 136, 4, "R", False, 0, signed=True),
    _item("position_trajectory", 140, 4, "R", False, 0, signed=True),
    _item("present_input_voltage", 144, 2, "R", False, 120),
    _item("present_temperature", 146, 1, "R", False, 30),
)
"""The modelled items, by address. Indirect addresses / data are not included."""

BY_NAME = types.MappingProxyType({item.name: item for item in ITEMS})
"""Read-only mapping name -> ControlItem."""
BY_ADDRESS = types.MappingProxyType({item.address: item for item in ITEMS})
"""Read-only mapping start address -> ControlItem."""
TABLE_SIZE = 147
"""Bytes of the modelled table (addresses 0..146); reads beyond it are refused."""

MODEL_NUMBER = BY_NAME["model_number"]
FIRMWARE_VERSION = BY_NAME["firmware_version"]
OPERATING_MODE = BY_NAME["operating_mode"]
DRIVE_MODE = BY_NAME["drive_mode"]
REALTIME_TICK = BY_NAME["realtime_tick"]
HOMING_OFFSET = BY_NAME["homing_offset"]
TORQUE_ENABLE = BY_NAME["torque_enable"]
LED = BY_NAME["led"]
STATUS_RETURN_LEVEL = BY_NAME["status_return_level"]
HARDWARE_ERROR_STATUS = BY_NAME["hardware_error_status"]
PROFILE_ACCELERATION = BY_NAME["profile_acceleration"]
PROFILE_VELOCITY = BY_NAME["profile_velocity"]
GOAL_POSITION = BY_NAME["goal_position"]
MOVING = BY_NAME["moving"]
PRESENT_VELOCITY = BY_NAME["present_velocity"]
PRESENT_POSITION = BY_NAME["present_position"]


def radians_to_counts(angle_rad, zero_offset_counts=DEFAULT_ZERO_OFFSET_COUNTS):
    """Convert a pan angle to the nearest position count.

    Parameters
    ----------
    angle_rad : float
        Angle, rad (finite).
    zero_offset_counts : int
        Count at which the angle is zero.

    Returns
    -------
    int
        Position, counts.
    """
    return int(round(angle_rad / RAD_PER_COUNT)) + int(zero_offset_counts)


def counts_to_radians(counts, zero_offset_counts=DEFAULT_ZERO_OFFSET_COUNTS):
    """Convert a position count (int or float) to a pan angle in rad."""
    return (counts - zero_offset_counts) * RAD_PER_COUNT


def velocity_units_to_rad_s(units):
    """Convert a velocity register value (0.229 rev/min units) to rad/s."""
    return units * RAD_S_PER_VELOCITY_UNIT


def rad_s_to_velocity_units(speed_rad_s):
    """Convert rad/s to the nearest velocity register value (0.229 rev/min units)."""
    return int(round(speed_rad_s / RAD_S_PER_VELOCITY_UNIT))
