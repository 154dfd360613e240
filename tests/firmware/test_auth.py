# The host link's authentication under both interpreters: HMAC-SHA256 against RFC 4231's vectors (and CPython's
# hmac where there is one), the verifier's refusals, and FLAG_AUTH frames through the parser.
import struct

from common import auth, frame
from common import messages as M

# RFC 4231 test cases 1-4 (keys up to 64 bytes: the link's keys are 32): key, data, HMAC-SHA256
RFC4231 = (
    (b"\x0b" * 20, b"Hi There", "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"),
    (b"Jefe", b"what do ya want for nothing?", "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"),
    (b"\xaa" * 20, b"\xdd" * 50, "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe"),
    (bytes(range(1, 26)), b"\xcd" * 50, "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b"),
)
KEY = bytes(range(32))
NONCE = b"\x01\x02\x03\x04\x05\x06\x07\x08"


def hexs(b):
    return "".join("%02x" % x for x in b)


def test_hmac_sha256_matches_rfc_4231():
    for key, data, want in RFC4231:
        assert hexs(auth.hmac_sha256(auth.pads(key), data)) == want


def test_hmac_sha256_matches_cpythons_hmac_where_there_is_one():
    try:
        import hmac
        import hashlib
    except ImportError:  # the unix port: the vectors above stand
        return
    for n in (1, 31, 32, 64):
        key = bytes(range(n))
        for data in (b"", b"x", bytes(range(200))):
            assert auth.hmac_sha256(auth.pads(key), data) == hmac.new(key, data, hashlib.sha256).digest()


def signed(msg_id, values, counter, pad=None, nonce=NONCE, seq=0, tamper=None):
    """The wire bytes of an authenticated frame, signed as ddr.link signs them."""
    n = M.SIZES[msg_id]
    out = bytearray(frame.MAX_WIRE_AUTH)
    struct.pack_into(M.FORMATS[msg_id], out, frame.PAYLOAD_AT, *values)
    struct.pack_into("<I", out, frame.PAYLOAD_AT + n, counter)
    flags = frame.FLAG_AUTH | frame.FLAG_ACK_REQ
    head = bytes((frame.VERSION << 4 | flags, msg_id, seq, n))
    mac = auth.sign(pad or auth.pads(KEY), nonce, head + bytes(out[frame.PAYLOAD_AT:frame.PAYLOAD_AT + n + 4]))
    for i in range(auth.MAC_LEN):
        out[frame.PAYLOAD_AT + n + 4 + i] = mac[i]
    if tamper is not None:
        out[frame.PAYLOAD_AT + tamper] ^= 1  # after signing: the MAC no longer matches (the CRC is taken below)
    w = frame.encode(msg_id, seq, None, n, M.SCHEMAS[msg_id], out, flags, auth.TRAILER)
    return bytes(out[:w])


def deliver(data, allow_auth=True):
    got = []
    p = frame.Parser(lambda i, s, f, b, n: got.append((i, f, bytes(b[:4 + n + auth.TRAILER]), n)), M.SCHEMAS,
                     M.SIZES, allow_auth)
    p.feed(data)
    return got, p


def test_an_authenticated_frame_passes_the_host_links_parser_and_only_that_one():
    data = signed(M.SET_MODE, (M.ARMED, 0), 1)
    got, p = deliver(data)
    assert len(got) == 1 and got[0][1] == frame.FLAG_AUTH | frame.FLAG_ACK_REQ and p.rejected() == 0
    got, p = deliver(data, allow_auth=False)  # the UART link knows no AUTH flag: an unknown flag, dropped
    assert got == [] and p.bad_version == 1
    bad = bytearray(data)
    bad[10] ^= 0x40  # a bit of the trailer flipped on the wire: the CRC covers it
    got, p = deliver(bytes(bad))
    assert got == [] and p.rejected() == 1


def check(v, data):
    got, _ = deliver(data)
    _, _, body, n = got[0]
    return v.check(body, n)


def test_the_verifier_refuses_forgeries_replays_and_reorders_and_keeps_its_state():
    v = auth.Verifier(auth.pads(KEY), NONCE)
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 5)) == auth.OK and v.last == 5
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 5)) == auth.STALE  # the same again: a replay
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 4)) == auth.STALE  # an older one: a reorder
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 6, pad=auth.pads(bytes(32)))) == auth.BAD_MAC  # another key
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 6, nonce=bytes(8))) == auth.BAD_MAC  # another connection's
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 6, tamper=0)) == auth.BAD_MAC  # the payload altered
    assert v.last == 5  # none of the refusals moved the counter
    assert check(v, signed(M.SET_MODE, (M.ARMED, 0), 6)) == auth.OK and v.last == 6
    assert check(auth.Verifier(None, NONCE), signed(M.SET_MODE, (M.ARMED, 0), 7)) == auth.NO_KEY


def test_keys_are_1_to_64_bytes():
    for key in (b"", bytes(65)):
        try:
            auth.pads(key)
        except ValueError:
            continue
        raise AssertionError("pads accepted a %d-byte key" % len(key))
