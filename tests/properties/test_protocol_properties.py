# The wire protocol's invariants (docs/protocol.md) as property tests: never raise, bounded memory, exact round
# trips, chunking invariance, integrity to the CRC's guarantee, resync after any single fault.
import random
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from common import frame
from common import host_messages as H
from common import messages as M
from ddr.faults import poisson_bound

RANGES = {"B": (0, 255), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 2**32 - 1), "i": (-(2**31), 2**31 - 1)}


def parser():
    got = []
    p = frame.Parser(lambda i, s, f, b, n: got.append((i, s, f, M.unpack(i, b))), M.SCHEMAS, M.SIZES)
    return p, got


@st.composite
def messages(draw):
    msg_id = draw(st.sampled_from(sorted(M.FORMATS)))
    values = tuple(draw(st.integers(*RANGES[c])) for c in M.FORMATS[msg_id][1:])
    return msg_id, values


def wire(msgs, seq0=0, flags=0):
    e = M.Encoder()
    e.seq = seq0
    return [bytes(e.encode(i, v, flags)) for i, v in msgs]


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2000), st.integers(1, 64))
def test_arbitrary_bytes_never_raise_in_any_chunking(data, chunk):
    p, got = parser()
    for i in range(0, len(data), chunk):
        p.feed(data[i:i + chunk])
    assert len(p._acc) == frame.MAX_BODY + 1 and len(p._body) == frame.MAX_BODY


def test_a_megabyte_without_a_delimiter_costs_one_overflow_and_no_memory():
    p, got = parser()
    junk = bytes(random.Random(1).randrange(1, 256) for _ in range(4096))
    for _ in range(256):
        p.feed(junk)
    assert p.overflow == 1 and len(p._acc) == frame.MAX_BODY + 1
    p.feed(wire([(M.ESTOP, (1,))])[0])
    assert [g[0] for g in got] == [M.ESTOP]


@settings(max_examples=300, deadline=None)
@given(st.lists(messages(), min_size=1, max_size=12), st.integers(0, 255), st.sampled_from([0, frame.FLAG_ACK_REQ]))
def test_round_trip_is_exact(msgs, seq0, flags):
    p, got = parser()
    for w in wire(msgs, seq0, flags):
        assert w[0] == 0 and w[-1] == 0 and 0 not in w[1:-1]
        assert len(w) <= frame.MAX_WIRE
        p.feed(w)
    assert [(g[0], g[3]) for g in got] == msgs
    assert [g[1] for g in got] == [(seq0 + k) & 0xFF for k in range(len(msgs))]
    assert all(g[2] == flags for g in got)


@settings(max_examples=200, deadline=None)
@given(st.lists(messages(), min_size=1, max_size=8), st.lists(st.integers(1, 40), min_size=1, max_size=50))
def test_any_split_gives_the_same_messages(msgs, cuts):
    stream = b"".join(wire(msgs))
    p, got = parser()
    i = 0
    k = 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        p.feed(stream[i:i + n])
        i += n
        k += 1
    assert [(g[0], g[3]) for g in got] == msgs


def corrupt_frames(n_bits_max, trials, seed):
    rng = random.Random(seed)
    e = M.Encoder()
    for _ in range(trials):
        msg_id = rng.choice(sorted(M.FORMATS))
        values = tuple(rng.randint(*RANGES[c]) for c in M.FORMATS[msg_id][1:])
        good = bytearray(e.encode(msg_id, values))
        bits = rng.sample(range(8, (len(good) - 1) * 8), rng.randint(1, n_bits_max))
        for b in bits:
            good[b // 8] ^= 1 << (b % 8)
        yield msg_id, values, bytes(good)


def test_two_and_three_bit_errors_are_never_accepted():
    p, got = parser()
    for msg_id, values, bad in corrupt_frames(3, 20000, seed=2):
        before = len(got)
        p.feed(bad)
        assert len(got) == before or got[-1][3] == values, (msg_id, bad.hex())


def test_bursts_up_to_16_bits_are_never_accepted():
    rng = random.Random(3)
    e = M.Encoder()
    p, got = parser()
    for _ in range(20000):
        msg_id = rng.choice(sorted(M.FORMATS))
        values = tuple(rng.randint(*RANGES[c]) for c in M.FORMATS[msg_id][1:])
        good = bytearray(e.encode(msg_id, values))
        length = rng.randint(1, 16)
        start = rng.randrange(8, (len(good) - 1) * 8 - length + 1)
        pattern = rng.getrandbits(length) | 1 | (1 << (length - 1))  # a burst: first and last bits flipped
        for k in range(length):
            if pattern >> k & 1:
                good[(start + k) // 8] ^= 1 << ((start + k) % 8)
        p.feed(bytes(good))
    assert not got


def test_random_corruption_is_accepted_no_more_than_the_crc_allows():
    # every frame gets 4 to 24 random bit flips: beyond the guaranteed range, so acceptance is statistical
    rng = random.Random(4)
    e = M.Encoder()
    p, got = parser()
    trials = 40000
    for _ in range(trials):
        msg_id = rng.choice(sorted(M.FORMATS))
        values = tuple(rng.randint(*RANGES[c]) for c in M.FORMATS[msg_id][1:])
        good = bytearray(e.encode(msg_id, values))
        for b in rng.sample(range(8, (len(good) - 1) * 8), rng.randint(4, 24)):
            good[b // 8] ^= 1 << (b % 8)
        p.feed(bytes(good))
    bound = poisson_bound(trials * 2.0 ** -16)
    assert len(got) <= bound, (len(got), bound)


@settings(max_examples=300, deadline=None)
@given(st.lists(messages(), min_size=4, max_size=10), st.integers(0, 3), st.data())
def test_one_fault_costs_at_most_two_frames(msgs, kind, data):
    frames = wire(msgs)
    at = data.draw(st.integers(0, len(frames) - 1))
    f = bytearray(frames[at])
    if kind == 0:  # a garbage burst before the frame, possibly with zeros in it
        f = bytearray(data.draw(st.binary(min_size=1, max_size=40))) + f
    elif kind == 1:  # a byte dropped, delimiters included
        del f[data.draw(st.integers(0, len(f) - 1))]
    elif kind == 2:  # a byte inserted
        k = data.draw(st.integers(0, len(f)))
        f[k:k] = bytes([data.draw(st.integers(0, 255))])
    else:  # a byte replaced
        k = data.draw(st.integers(0, len(f) - 1))
        f[k] = data.draw(st.integers(0, 255))
    frames[at] = bytes(f)
    p, got = parser()
    p.feed(b"".join(frames))
    delivered = [(g[0], g[3]) for g in got]
    lost = [m for m in msgs if m not in delivered]
    assert len(lost) <= 2
    # whatever is delivered is what was sent, in order
    it = iter(msgs)
    assert all(any(m == d for m in it) for d in delivered)


def test_schema_bytes_differ_for_a_changed_layout():
    from ddr import protocol

    a = protocol.fold("SET_SPEED hhH left_crad_s right_crad_s ttl_ms")  # ddr.protocol.schema_text(0x10)
    b = protocol.fold("SET_SPEED hhH left_mm_s right_mm_s ttl_ms")
    assert a == M.SCHEMAS[M.SET_SPEED] and a != b
    assert struct.calcsize(M.FORMATS[M.TELEMETRY]) + frame.HEADER + 2 <= frame.MAX_BODY


def test_the_boards_schema_bytes_match_the_layout_texts():
    from ddr import protocol

    assert sorted(protocol.NAMES) == sorted(protocol.FORMATS)
    assert not set(M.FORMATS) & set(H.FORMATS)  # each message belongs to one link's module
    for msg_id in protocol.FORMATS:
        assert M.SCHEMAS[msg_id] == protocol.schema_byte(msg_id), protocol.name(msg_id)
        assert len(protocol.fields(msg_id)) == len(protocol.FORMATS[msg_id]) - 1


def test_the_boards_lookup_tables_follow_the_formats():
    # SIZES and SCHEMAS are bytes constants written out in messages.py: every id has its payload size and a
    # schema byte, and every other id is unknown (size 255, schema 0)
    # schema byte, and every other id is unknown (size 255, schema 0); UART_SIZES knows only the UART link's
    # messages (common.messages), so the host link's are unknown ids on the slave's line
    from ddr import protocol

    assert len(M.SIZES) == len(M.SCHEMAS) == len(M.UART_SIZES) == 256
    for msg_id in range(256):
        if msg_id in protocol.FORMATS:
            assert M.SIZES[msg_id] == struct.calcsize(protocol.FORMATS[msg_id]) <= frame.MAX_PAYLOAD, msg_id
        else:
            assert (M.SIZES[msg_id], M.SCHEMAS[msg_id]) == (255, 0), msg_id
        assert M.UART_SIZES[msg_id] == (M.SIZES[msg_id] if msg_id in M.FORMATS else 255), msg_id


class _ByteSource:
    """A board UART as the node reads it: readinto(one, 1) gives one byte, or None when nothing is waiting."""

    def __init__(self, data):
        self.data = data
        self.i = 0

    def readinto(self, buf, n):
        if self.i >= len(self.data):
            return None
        buf[0] = self.data[self.i]
        self.i += 1
        return 1


@settings(max_examples=200, deadline=None)
@given(st.lists(messages(), max_size=8), st.binary(max_size=80), st.integers(1, 50))
def test_pump_sees_what_feed_sees(msgs, junk, limit):
    stream = junk + b"".join(wire(msgs)) + junk
    a, got_a = parser()
    a.feed(stream)
    b, got_b = parser()
    src = _ByteSource(stream)
    one = bytearray(1)
    while b.pump(src.readinto, one, limit, False):
        pass
    c, got_c = parser()  # a frame a call, as the master reads
    src = _ByteSource(stream)
    while c.pump(src.readinto, one, limit, True):
        pass
    assert got_c == got_a and (c.frames, c.rejected()) == (a.frames, a.rejected())
    assert got_a == got_b
    assert (a.frames, a.rejected()) == (b.frames, b.rejected())
