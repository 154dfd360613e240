# The host link's authentication: HMAC-SHA256 built on hashlib.sha256 (the ESP8266 firmware has no hmac module),
# a per-connection nonce and a strictly increasing counter, so a frame cannot be forged, replayed or moved to
# another connection. Shared by the master and the host tools (docs/protocol.md, "Authentication").
#
# An authenticated frame carries, between its payload and its CRC, a trailer: counter u32 LE, then the first 8
# bytes of HMAC-SHA256(key, nonce || the body from ver_flags to the end of the counter).
import hashlib

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):  # type: ignore[misc]
        return x

TRAILER = const(12)  # counter (4) + MAC (8)
MAC_LEN = const(8)
NONCE_LEN = const(8)
KEY_LEN = const(32)
_BLOCK = const(64)  # SHA-256's block size
# results of Verifier.check (the host counts them by name: ddr.protocol)
OK = 0
NO_KEY = 1  # this board has no key: nothing authenticated is accepted
BAD_MAC = 2  # wrong key, wrong nonce (another connection's), or altered
STALE = 3  # counter not above the last accepted one: a replay or a reordering


def pads(key):
    """The HMAC key blocks (inner, outer) for a key of 1 to 64 bytes."""
    if not 0 < len(key) <= _BLOCK:
        raise ValueError("a link key is 1 to 64 bytes")
    ipad = bytearray(_BLOCK)
    opad = bytearray(_BLOCK)
    for i in range(_BLOCK):
        k = key[i] if i < len(key) else 0
        ipad[i] = k ^ 0x36
        opad[i] = k ^ 0x5C
    return bytes(ipad), bytes(opad)


def hmac_sha256(pad, *parts):
    """HMAC-SHA256 of the concatenated parts, with pad = pads(key)."""
    h = hashlib.sha256(pad[0])
    for p in parts:
        h.update(p)
    return hashlib.sha256(pad[1] + h.digest()).digest()


class Verifier:
    """One connection's side: its nonce and the last counter accepted (the caller counts the refusals)."""

    def __init__(self, pad, nonce):
        self.pad = pad  # pads(key), or None: no key on this board
        self.nonce = nonce
        self.last = 0  # the client's counters start at 1

    def check(self, body, size):
        """body: the frame's body (ver_flags first) with the trailer after its `size` payload bytes. Returns OK
        and takes the counter, or the reason; a refusal changes no replay state."""
        if self.pad is None:
            return NO_KEY
        at = 4 + size
        counter = body[at] | (body[at + 1] << 8) | (body[at + 2] << 16) | (body[at + 3] << 24)
        mac = hmac_sha256(self.pad, self.nonce, bytes(body[0:at + 4]))
        diff = 0
        for i in range(MAC_LEN):  # every byte compared, whatever the first difference: no timing hint
            diff |= mac[i] ^ body[at + 4 + i]
        if diff:
            return BAD_MAC
        if counter <= self.last:
            return STALE
        self.last = counter
        return OK


def sign(pad, nonce, signed):
    """The MAC for `signed` (header, payload and counter bytes) on the connection with this nonce."""
    return hmac_sha256(pad, nonce, signed)[:MAC_LEN]
