"""Resynchronising parser of the Open Interface sensor stream (Stream, opcode 148).

Frame layout: ``19 [n-bytes] [id][data...] [id][data...] ... [checksum]``; n-bytes
counts the bytes between itself and the checksum; the low byte of the sum of every
frame byte (header and checksum included) is 0.

The parser keeps state across :meth:`StreamParser.feed` calls, so data may arrive
in chunks of any size, one byte at a time included. It scans for the header with
``bytearray.find`` (C speed), checks length, checksum and the packet ids / sizes
against the model's table, and on any failure skips ONE byte and searches again,
so a valid frame that follows garbage (even garbage that contains 19s or a frame
cut short) is always found.

Counters
--------
good_frames
    Frames that validated and were returned.
corrupt_frames
    Rejected frame candidates: a 19 byte at which a frame could start but did not
    validate (bad n-bytes, unknown id, sizes not adding up, bad checksum, or not
    the expected id layout).
bytes_discarded
    Bytes skipped (not part of a returned frame). At any time
    ``bytes_fed == good frame bytes + bytes_discarded + buffered bytes``.
"""
from __future__ import annotations

import dataclasses
import operator
import struct

from dhc_hardware.create.packets import CREATE2, STREAM_HEADER, packet_table
from dhc_hardware.errors import HardwareConfigError


@dataclasses.dataclass(frozen=True)
class ParserStats:
    """Snapshot of the parser counters."""

    good_frames: int
    corrupt_frames: int
    bytes_discarded: int
    bytes_fed: int
    good_bytes: int
    buffered_bytes: int


class _Layout:
    """Precompiled struct of a frame body with a known id list."""

    def __init__(self, table, ids):
        fmt = ">"
        id_idx, value_idx, value_ids = [], [], []
        k = 0
        for pid in ids:
            fmt += "B"
            id_idx.append(k)
            k += 1
            for member in table.expand(pid):
                fmt += table.struct_format(member)
                value_idx.append(k)
                value_ids.append(member)
                k += 1
        self.ids = tuple(ids)
        self.struct = struct.Struct(fmt)
        self.n = self.struct.size
        if self.n > 255:
            raise HardwareConfigError(f"expected_ids: frame body of {self.n} bytes exceeds 255")
        self.length = self.n + 3
        self.value_ids = tuple(value_ids)
        self.get_ids = _getter(id_idx)
        self.get_values = _getter(value_idx)


def _getter(indices):
    if len(indices) == 1:
        i = indices[0]
        return lambda t: (t[i],)
    return operator.itemgetter(*indices)


class StreamParser:
    """Byte-stream to frames parser for one robot model.

    Parameters
    ----------
    model : str
        ``"create2"`` or ``"create1"``; ids and sizes are validated against its table.
    expected_ids : sequence of int, optional
        The ids requested with Stream (148), in order. When given, a frame must carry
        exactly these ids (the OI always sends them in request order); this rejects
        false headers after two bytes. When ``None`` any frame of valid ids is
        accepted (the last good id layout is tried first, so a steady stream is
        decoded with one precompiled struct either way).
    """

    def __init__(self, model=CREATE2, expected_ids=None):
        self._table = packet_table(model)
        self.model = model
        self._layout = None
        self._layouts = None  # body size n -> expected layouts of that size
        self._learned = None
        if expected_ids is not None:
            self.set_expected_ids(expected_ids)
        self._buf = bytearray()
        self.good_frames = 0
        self.corrupt_frames = 0
        self.bytes_discarded = 0
        self.bytes_fed = 0
        self.good_bytes = 0

    @property
    def expected_ids(self):
        """The expected id layout, or None."""
        return None if self._layout is None else self._layout.ids

    def set_expected_ids(self, expected_ids):
        """Change the expected id list (after a new Stream request); None accepts any."""
        if expected_ids is None:
            self._layout = self._layouts = None
            return
        self._layout = self._make_layout(expected_ids)
        self._layouts = {self._layout.n: [self._layout]}

    def add_expected_ids(self, expected_ids):
        """Also accept frames of another id list (a driver that switches between two
        Stream requests); frames of either layout are then returned."""
        if self._layout is None:
            raise HardwareConfigError("expected_ids: set_expected_ids first")
        layout = self._make_layout(expected_ids)
        self._layouts.setdefault(layout.n, []).append(layout)

    def _make_layout(self, expected_ids):
        ids = tuple(expected_ids)
        bad = [p for p in ids if not self._table.is_valid(p)]
        if not ids or bad:
            raise HardwareConfigError(f"expected_ids: invalid packet ids {bad or ids!r} "
                                      f"for {self.model}")
        return _Layout(self._table, ids)

    def reset(self):
        """Drop buffered bytes (counted as discarded), e.g. after a reconnect."""
        self.bytes_discarded += len(self._buf)
        self._buf.clear()

    def stats(self):
        """Return a :class:`ParserStats` snapshot."""
        return ParserStats(self.good_frames, self.corrupt_frames, self.bytes_discarded,
                           self.bytes_fed, self.good_bytes, len(self._buf))

    def feed(self, data):
        """Add received bytes and return the frames completed by them.

        Parameters
        ----------
        data : bytes-like
            Any number of received bytes (may be empty).

        Returns
        -------
        list[dict[int, int]]
            One dict per valid frame: single packet id -> value (group packets are
            expanded into their members). Never raises for any byte content.
        """
        buf = self._buf
        buf += data
        self.bytes_fed += len(data)
        total = len(buf)
        out = []
        pos = 0
        discarded = corrupt = good = good_bytes = 0
        layouts = self._layouts
        find = buf.find
        while True:
            i = find(STREAM_HEADER, pos)
            if i < 0:
                discarded += total - pos
                pos = total
                break
            discarded += i - pos
            pos = i
            if total - i < 2:
                break
            if layouts is not None:
                candidates = layouts.get(buf[i + 1])
                ok = False
                if candidates is not None:
                    end = i + candidates[0].length
                    if end > total:
                        break
                    if not sum(buf[i:end]) & 0xFF:
                        for layout in candidates:
                            values = layout.struct.unpack_from(buf, i + 2)
                            if layout.get_ids(values) == layout.ids:
                                out.append(dict(zip(layout.value_ids, layout.get_values(values))))
                                ok = True
                                break
            else:
                n = buf[i + 1]
                end = i + n + 3
                if n < 2:
                    ok = False
                elif end > total:
                    break
                elif sum(buf[i:end]) & 0xFF:
                    ok = False
                else:
                    frame = None
                    learned = self._learned
                    if learned is not None and learned.n == n:
                        values = learned.struct.unpack_from(buf, i + 2)
                        if learned.get_ids(values) == learned.ids:
                            frame = dict(zip(learned.value_ids, learned.get_values(values)))
                    if frame is None:
                        frame = self._decode_generic(buf, i + 2, i + 2 + n)
                    ok = frame is not None
                    if ok:
                        out.append(frame)
            if ok:
                good += 1
                good_bytes += end - i
                pos = end
            else:
                corrupt += 1
                discarded += 1
                pos = i + 1
        if pos:
            del buf[:pos]
        self.good_frames += good
        self.corrupt_frames += corrupt
        self.bytes_discarded += discarded
        self.good_bytes += good_bytes
        return out

    def _decode_generic(self, buf, start, stop):
        """Walk an unknown frame body; on success remember its id layout (fast next time)."""
        sizes = self._table.sizes
        ids = []
        j = start
        while j < stop:
            pid = buf[j]
            size = sizes[pid]
            if size == 0 or j + 1 + size > stop:
                return None
            ids.append(pid)
            j += 1 + size
        layout = _Layout(self._table, ids)
        self._learned = layout
        values = layout.struct.unpack_from(buf, start)
        return dict(zip(layout.value_ids, layout.get_values(values)))
