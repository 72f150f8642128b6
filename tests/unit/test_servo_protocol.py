"""Protocol 2.0 packetizer: golden packets of the ROBOTIS e-Manual, dynamixel-sdk as reference."""
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dhc_hardware.errors import ProtocolError
from dhc_hardware.servo import protocol as p

SDK = PacketHandler(2.0)


def h(text):
    return bytes.fromhex(text)


# (builder output, e-Manual bytes): "Instruction Details" examples of the Protocol 2.0 page.
GOLDEN_INSTRUCTIONS = [
    (lambda: p.build_ping(1), "FF FF FD 00 01 03 00 01 19 4E"),
    (lambda: p.build_ping(p.BROADCAST_ID), "FF FF FD 00 FE 03 00 01 31 42"),
    (lambda: p.build_read(1, 132, 4), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
    (lambda: p.build_write(1, 116, (512).to_bytes(4, "little")),
     "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
    (lambda: p.build_reboot(1), "FF FF FD 00 01 03 00 08 2F 4E"),
    (lambda: p.build_sync_read(132, 4, [1, 2]), "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"),
    (lambda: p.build_sync_write(116, 4, {1: (150).to_bytes(4, "little"), 2: (170).to_bytes(4, "little")}),
     "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"),
    (lambda: p.encode_packet(1, p.Instruction.REG_WRITE, h("68 00 C8 00 00 00")),
     "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E"),
    (lambda: p.encode_packet(1, p.Instruction.ACTION), "FF FF FD 00 01 03 00 05 02 CE"),
    (lambda: p.encode_packet(1, p.Instruction.FACTORY_RESET, b"\x01"), "FF FF FD 00 01 04 00 06 01 A1 E6"),
    (lambda: p.encode_packet(1, p.Instruction.CLEAR, h("01 44 58 4C 22")),
     "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC"),
    (lambda: p.encode_packet(p.BROADCAST_ID, p.Instruction.BULK_READ, h("01 90 00 02 00 02 92 00 01 00")),
     "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"),
]

# (e-Manual status bytes, id, error, params)
GOLDEN_STATUS = [
    ("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", 1, 0, "06 04 26"),  # ping: XM430-W210, fw 38
    ("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D", 2, 0, "06 04 26"),
    ("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0", 1, 0, "A6 00 00 00"),  # present position 166
    ("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE", 2, 0, "1F 08 00 00"),  # 2079
    ("FF FF FD 00 01 04 00 55 00 A1 0C", 1, 0, ""),  # write acknowledged
    ("FF FF FD 00 01 06 00 55 00 77 00 C3 69", 1, 0, "77 00"),  # bulk read: voltage 119
    ("FF FF FD 00 02 05 00 55 00 24 8B A9", 2, 0, "24"),  # temperature 36
]


@pytest.mark.parametrize("build, expected", GOLDEN_INSTRUCTIONS)
def test_instruction_packets_match_the_emanual(build, expected):
    assert build().hex(" ").upper() == expected


@pytest.mark.parametrize("wire, dxl_id, error, params", GOLDEN_STATUS)
def test_status_packets_match_the_emanual(wire, dxl_id, error, params):
    status = p.parse_status_packet(h(wire))
    assert (status.packet_id, status.error, status.params) == (dxl_id, error, h(params))
    assert p.encode_status(dxl_id, error, h(params)) == h(wire)


def test_ping_status_decodes_model_and_firmware():
    status = p.parse_status_packet(h(GOLDEN_STATUS[0][0]))
    assert status.params[0] | status.params[1] << 8 == 1030 and status.params[2] == 38
    assert int.from_bytes(p.parse_status_packet(h(GOLDEN_STATUS[2][0])).params, "little") == 166


def test_crc_check_value():
    # CRC-16/UMTS (= BUYPASS) check value of "123456789": the e-Manual's poly-0x8005 CRC.
    assert p.crc16(b"123456789") == 0xFEE8
    assert p.crc16(h("FF FF FD 00 01 03 00 01")) == 0x4E19


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_crc_equals_dynamixel_sdk(data):
    assert p.crc16(data) == SDK.updateCRC(0, list(data), len(data))


def _sdk_tx_list(dxl_id, instruction, params):
    tx = [0] * (10 + len(params))
    tx[4], tx[5], tx[6], tx[7] = dxl_id, (len(params) + 3) & 0xFF, (len(params) + 3) >> 8, instruction
    tx[8:8 + len(params)] = list(params)
    return tx


def _sdk_stuffed_packet(dxl_id, instruction, params):
    """The packet dynamixel-sdk's own primitives define: addStuffing, header, updateCRC."""
    packet = SDK.addStuffing(_sdk_tx_list(dxl_id, instruction, params))
    packet[0:4] = [0xFF, 0xFF, 0xFD, 0x00]
    crc = SDK.updateCRC(0, packet, len(packet) - 2)
    packet[-2:] = [crc & 0xFF, crc >> 8]
    return bytes(packet)


class _CapturePort:
    is_using = False

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.sent = bytes(packet)
        return len(packet)


ids = st.one_of(st.integers(0, p.MAX_DEVICE_ID), st.just(p.BROADCAST_ID))
instructions = st.sampled_from([int(i) for i in p.Instruction if i != p.Instruction.STATUS])
# params biased towards the bytes of the header so that stuffing happens often
params_st = st.lists(st.sampled_from([0xFF, 0xFD, 0x00, 0x55]) | st.integers(0, 255),
                     max_size=120).map(bytes)


@settings(max_examples=300, deadline=None)
@given(ids, instructions, params_st)
def test_packets_equal_dynamixel_sdk_packets(dxl_id, instruction, params):
    ours = p.encode_packet(dxl_id, instruction, params)
    assert ours == _sdk_stuffed_packet(dxl_id, instruction, params)
    if b"\xff\xff\xfd" not in params:
        # dynamixel-sdk 4.1.0 txPacket drops its own stuffing (addStuffing rebinds the list),
        # so its wire bytes are comparable only when no stuffing is needed.
        port = _CapturePort()
        assert SDK.txPacket(port, _sdk_tx_list(dxl_id, instruction, params)) == COMM_SUCCESS
        assert port.sent == ours


class _ReplayPort:
    """Feeds bytes to dynamixel-sdk's rxPacket like a serial port would."""

    def __init__(self, data):
        self.data = bytearray(data)
        self.is_using = True

    def readPort(self, length):
        out, self.data = bytes(self.data[:length]), self.data[length:]
        return out

    def isPacketTimeout(self):
        return not self.data


@settings(max_examples=200, deadline=None)
@given(st.integers(0, p.MAX_DEVICE_ID), st.integers(0, 255), params_st)
def test_status_packets_are_accepted_by_dynamixel_sdk(dxl_id, error, params):
    wire = p.encode_status(dxl_id, error, params)
    rx, result = SDK.rxPacket(_ReplayPort(wire), False)
    assert result == COMM_SUCCESS                      # header, length and CRC accepted
    assert rx[4] == dxl_id and rx[8] == error
    if b"\xff\xff\xfd" not in params:
        assert bytes(rx[9:9 + len(params)]) == params
    else:
        # dynamixel-sdk 4.1.0 removes stuffing in place and mis-decodes overlapping patterns
        # (params FF FF FD FF FD FD came back as FF FF FD FF FD 2A): stuffed packets are
        # checked against the specification instead (every FF FF FD of the instruction and
        # parameter field is followed by an added FD, and removing those gives the params)
        field = wire[7:-2]                              # instruction, error, stuffed parameters
        assert p.unstuff(field) == bytes([wire[7], error]) + params
        i = field.find(b"\xff\xff\xfd")
        while i >= 0:
            assert field[i + 3:i + 4] == b"\xfd"
            i = field.find(b"\xff\xff\xfd", i + 4)


@settings(max_examples=500, deadline=None)
@given(st.lists(st.sampled_from([0xFF, 0xFD]) | st.integers(0, 255), max_size=200).map(bytes))
def test_stuffing_round_trips(payload):
    stuffed = p.stuff(payload)
    assert p.unstuff(stuffed) == payload
    # every FF FF FD on the wire is followed by the stuffing FD
    i = stuffed.find(b"\xff\xff\xfd")
    while i >= 0:
        assert stuffed[i + 3:i + 4] == b"\xfd"
        i = stuffed.find(b"\xff\xff\xfd", i + 1)
    assert len(stuffed) == len(payload) + payload.count(b"\xff\xff\xfd")


def test_stuffing_example_of_the_spec():
    assert p.stuff(h("FF FF FD")) == h("FF FF FD FD")
    assert p.stuff(h("01 FF FF FD 02 FF FF FD")) == h("01 FF FF FD FD 02 FF FF FD FD")
    assert p.unstuff(h("FF FF FD FD 00")) == h("FF FF FD 00")


def test_unstuff_rejects_a_bare_header_in_a_payload():
    with pytest.raises(ProtocolError):
        p.unstuff(h("01 FF FF FD 00"))
    with pytest.raises(ProtocolError):
        p.unstuff(h("FF FF FD"))


def test_stuffed_status_packet_decodes():
    wire = p.encode_status(1, 0, h("FF FF FD 7F"))
    assert wire[5] == 4 + 4 + 1  # LEN counts the stuffing byte
    assert p.parse_status_packet(wire).params == h("FF FF FD 7F")


garbage_st = st.binary(max_size=40).filter(lambda g: b"\xff\xff\xfd" not in g)
status_st = st.tuples(st.integers(0, p.MAX_DEVICE_ID), st.integers(0, 255), params_st)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(st.lists(st.tuples(garbage_st, status_st), min_size=1, max_size=4), garbage_st,
       st.integers(1, 17))
def test_parser_recovers_status_packets_embedded_in_garbage(items, tail, chunk):
    stream = b"".join(g + p.encode_status(*s) for g, s in items) + tail
    parser = p.StatusParser()
    found = []
    for i in range(0, len(stream), chunk):
        parser.feed(stream[i:i + chunk])
        while (packet := parser.next_packet()) is not None:
            found.append((packet.packet_id, packet.error, packet.params))
    assert found == [s for _, s in items]


def test_parser_accepts_one_byte_at_a_time():
    wire = h(GOLDEN_STATUS[2][0])
    parser = p.StatusParser()
    results = []
    for byte in b"\x00\xff\x13\xff\xff" + wire:
        parser.feed(byte)
        results.append(parser.next_packet())
    assert results[:-1] == [None] * (len(results) - 1)
    assert results[-1] == p.StatusPacket(1, 0, h("A6 00 00 00"))


def test_corrupted_crc_is_rejected_then_parsing_continues():
    good = h(GOLDEN_STATUS[2][0])
    bad = bytearray(good)
    bad[9] ^= 0x01  # one data bit flipped in transit
    parser = p.StatusParser()
    parser.feed(bytes(bad) + good)
    with pytest.raises(p.CrcMismatchError) as info:
        parser.next_packet()
    assert isinstance(info.value, ProtocolError) and info.value.packet_id == 1
    assert parser.next_packet() == p.StatusPacket(1, 0, h("A6 00 00 00"))
    assert parser.next_packet() is None


def test_bad_crc_bytes_rejected():
    bad = bytearray(h(GOLDEN_STATUS[0][0]))
    bad[-1] ^= 0xFF
    with pytest.raises(ProtocolError, match="CRC"):
        p.parse_status_packet(bytes(bad))


def test_bad_lengths_rejected():
    short = p.HEADER + h("01 02 00 55")  # LEN 2: no room for an error byte and a CRC
    with pytest.raises(p.PacketLengthError):
        p.parse_status_packet(short + h("00 00 00 00"))
    parser = p.StatusParser(max_length=64)
    parser.feed(p.HEADER + h("01 00 10 55 00"))  # LEN 4096 > 64
    with pytest.raises(p.PacketLengthError):
        parser.next_packet()
    with pytest.raises(ProtocolError):
        p.parse_status_packet(h(GOLDEN_STATUS[0][0]) + b"\x00")  # trailing byte
    with pytest.raises(ProtocolError):
        p.parse_status_packet(p.build_ping(1) + b"\x00")  # instruction packet, not status


def test_instruction_packets_are_skipped_by_the_status_parser():
    parser = p.StatusParser()
    parser.feed(p.build_write(1, 116, b"\x00\x02\x00\x00") + h(GOLDEN_STATUS[4][0]))
    assert parser.next_packet() == p.StatusPacket(1, 0, b"")


def test_generic_parser_decodes_instruction_packets():
    parser = p.PacketParser()
    parser.feed(p.build_sync_write(116, 4, {1: b"\xff\xff\xfd\x00"}))
    packet = parser.next_packet()
    assert packet == p.Packet(p.BROADCAST_ID, p.Instruction.SYNC_WRITE, h("74 00 04 00 01 FF FF FD 00"))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_parser_never_crashes_on_arbitrary_bytes(data):
    parser = p.StatusParser()
    parser.feed(data)
    for _ in range(len(data) + 1):
        try:
            packet = parser.next_packet()
        except ProtocolError:
            continue
        if packet is None:
            break
        assert isinstance(packet, p.StatusPacket) and 0 <= packet.packet_id <= p.MAX_DEVICE_ID


@pytest.mark.parametrize("error, alert, number", [
    (0x00, False, p.ErrorNumber.NONE), (0x01, False, p.ErrorNumber.RESULT_FAIL),
    (0x02, False, p.ErrorNumber.INSTRUCTION), (0x03, False, p.ErrorNumber.CRC),
    (0x04, False, p.ErrorNumber.DATA_RANGE), (0x05, False, p.ErrorNumber.DATA_LENGTH),
    (0x06, False, p.ErrorNumber.DATA_LIMIT), (0x07, False, p.ErrorNumber.ACCESS),
    (0x80, True, p.ErrorNumber.NONE), (0x87, True, p.ErrorNumber.ACCESS),
])
def test_error_byte_decoding(error, alert, number):
    info = p.decode_error(error)
    assert (info.alert, info.number) == (alert, number)
    status = p.StatusPacket(1, error, b"")
    assert (status.alert, status.error_number) == (alert, number)


def test_error_byte_decoding_matches_sdk_texts():
    assert "CRC" in p.decode_error(0x03).description and "CRC" in SDK.getRxPacketError(0x03)
    assert p.decode_error(0x09).description == "unknown error number 9"
    with pytest.raises(ProtocolError):
        p.decode_error(256)


@pytest.mark.parametrize("build", [
    lambda: p.build_ping(253), lambda: p.build_read(1, 70000, 1), lambda: p.build_read(1, 0, -1),
    lambda: p.build_write(1, 116, b""), lambda: p.build_sync_read(132, 4, []),
    lambda: p.build_sync_write(116, 4, {1: b"\x00"}), lambda: p.encode_status(254, 0),
    lambda: p.encode_packet(1, 256),
])
def test_invalid_builder_arguments_raise_protocol_error(build):
    with pytest.raises(ProtocolError):
        build()
