"""Stream (148) frame parser: golden frame, resync after garbage, counters, fuzzing."""
import random

import pytest
from hypothesis import given, settings, strategies as st

from dhc_hardware.create.driver import DEFAULT_STREAM_IDS
from dhc_hardware.create.packets import CREATE1, CREATE2, build_stream_frame, packet_table
from dhc_hardware.create.stream_parser import StreamParser
from dhc_hardware.errors import HardwareConfigError

DET = settings(derandomize=True, max_examples=150, deadline=None)
IDS = DEFAULT_STREAM_IDS[CREATE2]


def _value(table, pid, rng):
    spec = table.spec(pid)
    bits = 8 * spec.size
    if spec.signed:
        return rng.randint(-(1 << bits - 1), (1 << bits - 1) - 1)
    return rng.randint(0, (1 << bits) - 1)


def _frames(n, seed=0, ids=IDS, model=CREATE2):
    table = packet_table(model)
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        values = {p: _value(table, p, rng) for p in ids}
        out.append((build_stream_frame(ids, values, model), values))
    return out


def test_spec_example_frame():
    for p in (StreamParser(CREATE2, [29, 13]), StreamParser(CREATE2)):
        assert p.feed(bytes([19, 5, 29, 2, 25, 13, 0, 163])) == [{29: 537, 13: 0}]
        assert (p.good_frames, p.corrupt_frames, p.bytes_discarded) == (1, 0, 0)


def test_one_byte_at_a_time_equals_bulk():
    wire = b"".join(f for f, _ in _frames(20))
    bulk = StreamParser(CREATE2, IDS).feed(wire)
    p = StreamParser(CREATE2, IDS)
    trickle = [fr for b in wire for fr in p.feed(bytes([b]))]
    assert trickle == bulk and len(bulk) == 20


def test_corrupt_frame_is_rejected_and_next_recovered():
    (f1, v1), (f2, v2), (f3, v3) = _frames(3, seed=4)
    bad = bytearray(f2)
    bad[5] ^= 0x40  # data byte flipped: checksum fails
    p = StreamParser(CREATE2, IDS)
    assert p.feed(f1 + bytes(bad) + f3) == [v1, v3]
    assert p.good_frames == 2 and p.corrupt_frames >= 1
    assert p.bytes_discarded == len(bad)


def test_truncated_frame_then_valid_frame():
    (f1, v1), (f2, v2) = _frames(2, seed=5)
    p = StreamParser(CREATE2, IDS)
    assert p.feed(f1[:20] + f2) == [v2]  # the cut frame's header is rejected, f2 found
    assert p.corrupt_frames == 1 and p.bytes_discarded == 20


def test_layout_mismatch_rejected_only_in_expected_mode():
    frame = build_stream_frame([29, 13], {29: 537, 13: 0})
    strict = StreamParser(CREATE2, [13, 29])
    assert strict.feed(frame) == [] and strict.corrupt_frames == 1
    assert StreamParser(CREATE2).feed(frame) == [{29: 537, 13: 0}]


def test_generic_mode_validates_ids_and_sizes():
    # id 99 does not exist; id 43 is not a Create 1 packet; sizes must add up to n.
    for body in ([99, 0], [29, 2, 25, 13]):
        raw = bytearray([19, len(body), *body])
        raw.append((-sum(raw)) & 0xFF)
        p = StreamParser(CREATE2)
        assert p.feed(bytes(raw)) == [] and p.corrupt_frames == 1
    raw = bytearray([19, 3, 43, 0, 5])
    raw.append((-sum(raw)) & 0xFF)
    assert StreamParser(CREATE2).feed(bytes(raw)) == [{43: 5}]
    assert StreamParser(CREATE1).feed(bytes(raw)) == []


def test_group_packet_in_stream_is_expanded():
    table = packet_table(CREATE2)
    values = {p: 0 for p in table.expand(100)}
    values.update({43: -5, 44: 1234, 35: 2})
    frame = build_stream_frame([100], values)
    for p in (StreamParser(CREATE2, [100]), StreamParser(CREATE2)):
        (out,) = p.feed(frame)
        assert out[43] == -5 and out[44] == 1234 and out[35] == 2 and len(out) == 52


def test_create1_default_stream():
    frames = _frames(3, seed=2, ids=DEFAULT_STREAM_IDS[CREATE1], model=CREATE1)
    p = StreamParser(CREATE1, DEFAULT_STREAM_IDS[CREATE1])
    assert p.feed(b"".join(f for f, _ in frames)) == [v for _, v in frames]


def test_bad_configuration():
    with pytest.raises(HardwareConfigError):
        StreamParser(CREATE1, [43])
    with pytest.raises(HardwareConfigError):
        StreamParser(CREATE2, [])
    with pytest.raises(HardwareConfigError):
        StreamParser("create3")
    with pytest.raises(HardwareConfigError, match="exceeds 255"):
        StreamParser(CREATE2, [100, 100, 100, 100])


def test_reset_discards_partial_frame():
    (f1, v1), = _frames(1)
    p = StreamParser(CREATE2, IDS)
    assert p.feed(f1[:10]) == []
    p.reset()
    assert p.feed(f1[10:]) == [] and p.feed(f1) == [v1]
    s = p.stats()
    assert s.bytes_fed == s.good_bytes + s.bytes_discarded + s.buffered_bytes


@DET
@given(st.binary(max_size=2000), st.booleans())
def test_random_bytes_never_raise_and_counters_add_up(junk, strict):
    p = StreamParser(CREATE2, IDS if strict else None)
    out = p.feed(junk[: len(junk) // 2]) + p.feed(junk[len(junk) // 2:])
    s = p.stats()
    assert s.good_frames == len(out)
    assert s.bytes_fed == len(junk) == s.good_bytes + s.bytes_discarded + s.buffered_bytes
    assert s.buffered_bytes <= 258


no19 = st.binary(max_size=60).map(lambda b: bytes(x for x in b if x != 19))


@DET
@given(st.lists(no19, min_size=1, max_size=12), st.integers(0, 1000))
def test_frames_in_garbage_without_headers_all_recovered_exact_counts(garbages, seed):
    frames = _frames(len(garbages), seed=seed)
    wire = b"".join(g + f for g, (f, _) in zip(garbages, frames))
    p = StreamParser(CREATE2, IDS)
    assert p.feed(wire) == [v for _, v in frames]
    assert p.good_frames == len(frames)
    assert p.corrupt_frames == 0
    assert p.bytes_discarded == sum(map(len, garbages))


def _is_subsequence(needles, hay):
    it = iter(hay)
    return all(any(n == h for h in it) for n in needles)


@DET
@given(st.lists(st.binary(max_size=80), min_size=1, max_size=10), st.integers(0, 1000),
       st.booleans(), st.integers(1, 64))
def test_frames_in_arbitrary_garbage_all_recovered(garbages, seed, strict, chunk):
    # Garbage may contain 19s (false headers) and cut frames; every real frame must come
    # out, in order, whatever the chunking. Trailing zero bytes let a pending false
    # candidate resolve, as the next stream frames would on a live link.
    frames = _frames(len(garbages), seed=seed)
    wire = b"".join(g + f for g, (f, _) in zip(garbages, frames)) + bytes(300)
    p = StreamParser(CREATE2, IDS if strict else None)
    out = []
    for i in range(0, len(wire), chunk):
        out += p.feed(wire[i:i + chunk])
    assert _is_subsequence([v for _, v in frames], out)
    assert p.good_frames == len(out) >= len(frames)
    s = p.stats()
    assert s.bytes_fed == s.good_bytes + s.bytes_discarded + s.buffered_bytes


def test_two_expected_layouts_are_both_accepted():
    a, b = (7, 19, 35), (7, 19, 35, 20)
    values = {7: 0, 19: -3, 35: 2, 20: 4}
    p = StreamParser(CREATE1, a)
    p.add_expected_ids(b)
    data = build_stream_frame(a, values, CREATE1) + build_stream_frame(b, values, CREATE1) \
        + build_stream_frame((7, 35), values, CREATE1)
    frames = p.feed(data)
    assert frames == [{7: 0, 19: -3, 35: 2}, {7: 0, 19: -3, 35: 2, 20: 4}]
    assert p.corrupt_frames == 1 and p.expected_ids == a
    with pytest.raises(HardwareConfigError):
        StreamParser(CREATE1).add_expected_ids(b)
