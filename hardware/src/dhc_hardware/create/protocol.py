"""Pure encoders (and a command decoder) of the iRobot Create Open Interface.

Every encoder returns the exact bytes to write; arguments are range-checked and a
bad argument raises :class:`~dhc_hardware.errors.ProtocolError` (a value the OI
cannot carry) or :class:`~dhc_hardware.errors.HardwareConfigError` (an unsupported
model / baud rate / stream request). All 2-byte values are big-endian two's
complement.

Golden example from the spec: ``drive(-200, 500) == bytes([137, 255, 56, 1, 244])``
(opcode, velocity high, velocity low, radius high, radius low: five bytes).
"""
from __future__ import annotations

import dataclasses
import enum
import math
import operator

from dhc_hardware.create.packets import CREATE1, CREATE2, packet_table, stream_frame_size, \
    validate_model
from dhc_hardware.errors import HardwareConfigError, ProtocolError


class Opcode(enum.IntEnum):
    """Open Interface opcodes used by dhc (the Create 1 has no RESET or STOP)."""

    RESET = 7
    START = 128
    BAUD = 129
    CONTROL = 130
    SAFE = 131
    FULL = 132
    DRIVE = 137
    SENSORS = 142
    DRIVE_DIRECT = 145
    STREAM = 148
    QUERY_LIST = 149
    PAUSE_RESUME_STREAM = 150
    STOP = 173


BAUD_RATES = (300, 600, 1200, 2400, 4800, 9600, 14400, 19200, 28800, 38400, 57600, 115200)
"""Baud rate of each Baud (129) code 0..11."""
DEFAULT_BAUD = {CREATE2: 115200, CREATE1: 57600}
BAUD_CHANGE_WAIT_S = 0.1
"""Wait after a Baud command before talking at the new rate."""
STREAM_PERIOD_S = 0.015
MAX_WHEEL_SPEED_MM_S = 500
MAX_RADIUS_MM = 2000
RADIUS_STRAIGHT = 0x7FFF
"""Drive straight (the spec also accepts 0x8000, see :data:`RADIUS_STRAIGHT_ALT`)."""
RADIUS_STRAIGHT_ALT = -0x8000
RADIUS_TURN_CW = -1
RADIUS_TURN_CCW = 1


def stream_bandwidth_bytes(baud):
    """Bytes that fit in one 15 ms stream slot at ``baud`` (8N1: 10 bits a byte).

    172 at 115200 baud, 86 at 57600.
    """
    if baud not in BAUD_RATES:
        raise HardwareConfigError(f"baud: {baud!r} is not one of {BAUD_RATES}")
    return int(baud * STREAM_PERIOD_S / 10)


def _as_int(name, value, lo, hi):
    if isinstance(value, bool):
        raise ProtocolError(f"{name}: expected an integer, got bool {value!r}")
    if isinstance(value, float):
        if not math.isfinite(value) or value != int(value):
            raise ProtocolError(f"{name}: {value!r} is not an integer")
        value = int(value)
    try:
        value = operator.index(value)
    except TypeError:
        raise ProtocolError(f"{name}: expected an integer, got {type(value).__name__}") from None
    if not lo <= value <= hi:
        raise ProtocolError(f"{name}: {value} outside [{lo}, {hi}]")
    return value


def _i16(value):
    return (value & 0xFFFF).to_bytes(2, "big")


def start():
    """Start (128): open the OI, robot goes to Passive mode."""
    return bytes((Opcode.START,))


def safe():
    """Safe (131): Safe mode (cliff / wheel-drop / charger protection stays on)."""
    return bytes((Opcode.SAFE,))


def full():
    """Full (132): Full mode, robot protections OFF. dhc never sends this while driving."""
    return bytes((Opcode.FULL,))


def stop(model=CREATE2):
    """Stop (173), Create 2 only: end streams, OI goes Off."""
    if validate_model(model) != CREATE2:
        raise HardwareConfigError(f"model: the {model} OI has no Stop (173) command")
    return bytes((Opcode.STOP,))


def reset(model=CREATE2):
    """Reset (7), Create 2 only: reboot as if the battery had been re-inserted."""
    if validate_model(model) != CREATE2:
        raise HardwareConfigError(f"model: the {model} OI has no Reset (7) command")
    return bytes((Opcode.RESET,))


def baud(rate_bps):
    """Baud (129) [code]; ``rate_bps`` one of :data:`BAUD_RATES`. Wait 100 ms afterwards."""
    if rate_bps not in BAUD_RATES or isinstance(rate_bps, bool):
        raise HardwareConfigError(f"baud: {rate_bps!r} is not one of {BAUD_RATES}")
    return bytes((Opcode.BAUD, BAUD_RATES.index(rate_bps)))


def drive(velocity_mm_s, radius_mm):
    """Drive (137) [velocity hi lo] [radius hi lo].

    Parameters
    ----------
    velocity_mm_s : int
        Mean wheel velocity, -500..500 mm/s (negative = backwards).
    radius_mm : int
        Turn radius -2000..2000 mm (positive turns left / counter-clockwise), or a
        special value: :data:`RADIUS_STRAIGHT` (0x7FFF), :data:`RADIUS_STRAIGHT_ALT`
        (0x8000 given as -32768 or 32768), :data:`RADIUS_TURN_CW` (-1) or
        :data:`RADIUS_TURN_CCW` (1). Radius 0 has no defined meaning and is refused.
    """
    v = _as_int("velocity_mm_s", velocity_mm_s, -MAX_WHEEL_SPEED_MM_S, MAX_WHEEL_SPEED_MM_S)
    r = _as_int("radius_mm", radius_mm, -0x8000, 0x8000)
    if r == 0x8000:
        r = RADIUS_STRAIGHT_ALT
    if r not in (RADIUS_STRAIGHT, RADIUS_STRAIGHT_ALT) and not -MAX_RADIUS_MM <= r <= MAX_RADIUS_MM:
        raise ProtocolError(f"radius_mm: {r} outside [-2000, 2000] and not a special radius")
    if r == 0:
        raise ProtocolError("radius_mm: 0 is ambiguous; use RADIUS_STRAIGHT or RADIUS_TURN_CW/CCW")
    return bytes((Opcode.DRIVE,)) + _i16(v) + _i16(r)


def drive_direct(*, right_mm_s, left_mm_s):
    """Drive Direct (145) [right hi lo] [left hi lo]: RIGHT wheel first, -500..500 mm/s each."""
    r = _as_int("right_mm_s", right_mm_s, -MAX_WHEEL_SPEED_MM_S, MAX_WHEEL_SPEED_MM_S)
    lft = _as_int("left_mm_s", left_mm_s, -MAX_WHEEL_SPEED_MM_S, MAX_WHEEL_SPEED_MM_S)
    return bytes((Opcode.DRIVE_DIRECT,)) + _i16(r) + _i16(lft)


def _packet_id(table, value, name="packet_id"):
    pid = _as_int(name, value, 0, 255)
    if not table.is_valid(pid):
        raise ProtocolError(f"{name}: packet {pid} does not exist on {table.model}")
    return pid


def sensors(packet_id, model=CREATE2):
    """Sensors (142) [id]: one packet (or group); the reply is its raw data bytes."""
    return bytes((Opcode.SENSORS, _packet_id(packet_table(model), packet_id)))


def _id_list(packet_ids, model):
    table = packet_table(model)
    ids = [_packet_id(table, p, f"packet_ids[{i}]") for i, p in enumerate(packet_ids)]
    if not 1 <= len(ids) <= 255:
        raise ProtocolError(f"packet_ids: {len(ids)} ids, need 1..255")
    return ids


def query_list(packet_ids, model=CREATE2):
    """Query List (149) [n] [ids...]: the reply is the raw data bytes in request order."""
    ids = _id_list(packet_ids, model)
    return bytes((Opcode.QUERY_LIST, len(ids), *ids))


def stream(packet_ids, model=CREATE2, baud_bps=None):
    """Stream (148) [n] [ids...]: a frame every 15 ms.

    Parameters
    ----------
    packet_ids : sequence of int
        Packets to stream, in frame order.
    model : str
    baud_bps : int, optional
        Link baud rate (default: the model's default). A request whose frame does not
        fit the 15 ms bandwidth (172 bytes at 115200, 86 at 57600) raises
        HardwareConfigError: the robot would corrupt the stream.
    """
    ids = _id_list(packet_ids, model)
    rate = DEFAULT_BAUD[model] if baud_bps is None else baud_bps
    size = stream_frame_size(ids, model)
    limit = stream_bandwidth_bytes(rate)
    if size > limit:
        raise HardwareConfigError(
            f"packet_ids: a {size}-byte frame exceeds the {limit} bytes per 15 ms at {rate} baud")
    return bytes((Opcode.STREAM, len(ids), *ids))


FLUSH_LENGTH = 256
"""Zero bytes sent by :func:`flush`: the longest data of any OI command (Stream /
Query List with 255 ids: a count byte and 255 ids)."""


def flush():
    """:data:`FLUSH_LENGTH` zero bytes that complete any partially received command.

    The OI has no serial watchdog: a command cut off by a dying link (some of its
    data bytes missing) stays pending in the robot's parser, across a reconnect, and
    swallows the next bytes as its data -- Start and Safe included. Zero bytes fill
    the missing data with the smallest values (a zero count ends a Stream, Query
    List, Song or Script request; zero data bytes of Drive / Drive Direct / PWM are
    a stop or a short partial value that the stop command sent next overrides).
    Once the pending command is complete, the remaining zeros arrive at a command
    boundary, where 0 is no opcode and is ignored. 256 bytes take 22 ms at
    115200 baud (44 ms at 57600).

    Not covered: a cut Baud (129) command (a zero data byte selects 300 baud); the
    driver never sends Baud. Create 1 only: a cut Demo (136) would start demo 0, a cut
    Wait Event (158) would wait for event 0; neither is sent by the driver.
    """
    return bytes(FLUSH_LENGTH)


def pause_resume_stream(resume):
    """Pause/Resume Stream (150) [0 pause | 1 resume]."""
    if not isinstance(resume, bool):
        raise ProtocolError(f"resume: expected bool, got {resume!r}")
    return bytes((Opcode.PAUSE_RESUME_STREAM, int(resume)))


# ---------------------------------------------------------------------------------------
# Command decoding (device side: simulators, sniffers)

# Data-byte count of fixed-length opcodes. Opcodes not listed for a model are unknown
# there and skipped as one byte.
_FIXED_COMMON = {128: 0, 129: 1, 130: 0, 131: 0, 132: 0, 134: 0, 135: 0, 137: 4, 138: 1,
                 139: 3, 141: 1, 142: 1, 143: 0, 144: 3, 145: 4, 150: 1}
_FIXED = {
    CREATE2: {**_FIXED_COMMON, 7: 0, 133: 0, 136: 0, 146: 4, 162: 2, 163: 4, 164: 4, 165: 1,
              167: 15, 168: 3, 173: 0},
    CREATE1: {**_FIXED_COMMON, 136: 1, 147: 1, 151: 1, 153: 0, 154: 0, 155: 1, 156: 2, 157: 2,
              158: 1},
}
# Variable-length opcodes: (bytes before the count, multiplier of the count).
_VARIABLE = {
    CREATE2: {140: (1, 2), 148: (0, 1), 149: (0, 1)},
    CREATE1: {140: (1, 2), 148: (0, 1), 149: (0, 1), 152: (0, 1)},
}


@dataclasses.dataclass(frozen=True)
class Command:
    """One decoded OI command: opcode and its data bytes."""

    opcode: int
    data: bytes


class CommandDecoder:
    """Incremental decoder of host -> robot command bytes.

    Bytes that do not start a known command are skipped one at a time and counted
    in :attr:`unknown_bytes` (the real OI ignores them too).
    """

    def __init__(self, model=CREATE2):
        self.model = validate_model(model)
        self._fixed = _FIXED[model]
        self._variable = _VARIABLE[model]
        self._buf = bytearray()
        self.unknown_bytes = 0

    def reset(self):
        """Forget a partially received command."""
        self._buf.clear()

    @property
    def pending(self):
        """bytes: the start of a command whose data bytes have not all arrived yet."""
        return bytes(self._buf)

    def feed(self, data):
        """Add received bytes; return the list of complete :class:`Command` objects."""
        buf = self._buf
        buf += data
        out = []
        pos = 0
        while pos < len(buf):
            op = buf[pos]
            if op in self._fixed:
                length = self._fixed[op]
            elif op in self._variable:
                before, mult = self._variable[op]
                if pos + before + 1 >= len(buf):
                    break
                length = before + 1 + mult * buf[pos + before + 1]
            else:
                self.unknown_bytes += 1
                pos += 1
                continue
            if pos + 1 + length > len(buf):
                break
            out.append(Command(op, bytes(buf[pos + 1:pos + 1 + length])))
            pos += 1 + length
        del buf[:pos]
        return out
