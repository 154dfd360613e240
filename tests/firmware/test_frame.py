# Framing and messages under both interpreters: CRC check values, exact bytes, round trips, resync, rejections.
from common import frame
from common import messages as M


def collector():
    got = []
    p = frame.Parser(lambda i, s, f, b, n: got.append((i, s, f, M.unpack(i, b))), M.SCHEMAS, M.SIZES)
    return p, got


def test_crc16_mcrf4xx_check_value():
    assert frame.crc16(b"123456789") == 0x6F91


def test_the_crc_tables_are_the_reflected_polynomial():
    # frame.py writes the byte table out as two bytes constants (low and high halves): recompute every entry
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        assert frame._CRC_LO[i] == crc & 0xFF and frame._CRC_HI[i] == crc >> 8, i
    assert len(frame._CRC_LO) == len(frame._CRC_HI) == 256


def test_crc16_bit_by_bit():
    # the table-driven CRC against the definition, on every byte value and on slices of many lengths
    def slow(data, crc=0xFFFF):
        for b in data:
            crc ^= b
            for _ in range(8):
                crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        return crc

    data = bytes(range(256)) + b"\x00\xff" * 8
    assert frame.crc16(data) == slow(data)
    for n in range(40):
        assert frame.crc16(data[n:2 * n + 3]) == slow(data[n:2 * n + 3]), n


def test_exact_bytes_of_a_set_speed_frame():
    e = M.Encoder()
    wire = bytes(e.encode(M.SET_SPEED, (4500, -4500, 300)))
    assert wire[0] == 0 and wire[-1] == 0 and 0 not in wire[1:-1]
    body = bytes([0x10, 0x10, 0x00, 0x06]) + bytes([0x94, 0x11, 0x6C, 0xEE, 0x2C, 0x01])
    crc = frame.crc16(body + bytes([M.SCHEMAS[M.SET_SPEED]]))  # the schema byte: CRC'd last, not sent
    body += bytes([crc & 0xFF, crc >> 8])
    # COBS by hand: the body's one zero (seq) splits it into blocks of 2 and 9 bytes
    assert wire == b"\x00\x03\x10\x10" + bytes([len(body) - 3 + 1]) + body[3:] + b"\x00"


def test_every_message_round_trips_with_extremes():
    extremes = {"B": (0, 255), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 0xFFFFFFFF),
                "i": (-(1 << 31), (1 << 31) - 1)}
    e = M.Encoder()
    for msg_id in M.FORMATS:
        fmt = M.FORMATS[msg_id][1:]
        for k in (0, 1):
            values = tuple(extremes[c][k] for c in fmt)
            p, got = collector()
            p.feed(bytes(e.encode(msg_id, values)))
            assert got and got[-1][0] == msg_id and got[-1][3] == values, msg_id


def test_chunking_does_not_change_the_result():
    e = M.Encoder()
    stream = b"".join(bytes(e.encode(M.HEARTBEAT, (k * 1000, 1, 0, 0))) for k in range(6))
    ref, ref_got = collector()
    ref.feed(stream)
    for size in (1, 2, 3, 7, 16, 100):
        p, got = collector()
        for i in range(0, len(stream), size):
            p.feed(stream[i:i + size])
        assert got == ref_got, size
    assert len(ref_got) == 6


def test_garbage_between_frames_is_counted_and_skipped():
    e = M.Encoder()
    p, got = collector()
    p.feed(b"\xff\xfe\x13boot garbage ets Jan  8 2013" + bytes(e.encode(M.ESTOP, (3,))))
    assert [g[0] for g in got] == [M.ESTOP]
    assert p.rejected() >= 1


def test_a_flipped_bit_is_rejected():
    e = M.Encoder()
    good = bytes(e.encode(M.SET_GAINS, (2, 519000, 8650000, 300000)))
    for i in range(1, len(good) - 1):
        for bit in range(8):
            bad = bytearray(good)
            bad[i] ^= 1 << bit
            p, got = collector()
            p.feed(bytes(bad))
            assert not got, (i, bit)


def test_overflow_discards_until_the_next_delimiter():
    e = M.Encoder()
    p, got = collector()
    p.feed(b"\x01" * 500)
    p.feed(bytes(e.encode(M.HEARTBEAT, (1, 0, 0, 0))))
    assert p.overflow == 1 and len(got) == 1


def test_unknown_id_wrong_length_and_version_are_counted():
    e = M.Encoder()
    out = bytearray(frame.MAX_WIRE)
    p, got = collector()
    n = frame.encode(0x7E, 0, b"\x01", 1, 0, out, 0, 0)
    p.feed(out[:n])
    n = frame.encode(M.ESTOP, 0, b"\x01\x02", 2, M.SCHEMAS[M.ESTOP], out, 0, 0)
    p.feed(out[:n])
    n = frame.encode(M.ESTOP, 0, b"\x01", 1, M.SCHEMAS[M.ESTOP], out, frame.FLAG_AUTH, 0)
    p.feed(out[:n])
    assert not got
    assert p.unknown_id == 1 and p.bad_len == 1 and p.bad_version == 1


def test_sequence_numbers_wrap():
    e = M.Encoder()
    e.seq = 255
    p, got = collector()
    p.feed(bytes(e.encode(M.ESTOP, (1,))))
    p.feed(bytes(e.encode(M.ESTOP, (1,))))
    assert [g[1] for g in got] == [255, 0]


def test_runs_of_nonzero_bytes_of_every_length_are_rejected_cleanly():
    e = M.Encoder()
    for n in range(1, 120):
        p, got = collector()
        p.feed(b"\x00" + b"\x01" * n + b"\x00")
        p.feed(b"\x00" + b"\xff" * n + b"\x00")
        p.feed(bytes(e.encode(M.ESTOP, (1,))))
        assert [g[0] for g in got] == [M.ESTOP], n
