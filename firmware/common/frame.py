# Framing for every link: CRC-16/MCRF4XX with a per-message schema byte, COBS between 0x00 delimiters, and a
# parser with a fixed buffer that never raises and resyncs at the next 0x00 (docs/protocol.md, byte by byte).
#
# Body before COBS: ver_flags u8 | msg_id u8 | seq u8 | len u8 | payload (len) | crc u16 LE, the CRC taken over
# everything before it plus the message's schema byte, so two builds that disagree on a layout reject each other.
# Shared by the firmware and the host tools (imported, never copied); runs under CPython and MicroPython.
try:
    from micropython import const
except ImportError:  # CPython: const is the identity
    def const(x):  # type: ignore[misc]
        return x

VERSION = const(1)
FLAG_ACK_REQ = const(0x01)
FLAG_AUTH = const(0x02)  # the host link's authenticated frames: a trailer before the CRC (common/auth.py)
HEADER = const(4)
MAX_PAYLOAD = const(32)
_AUTH_TRAILER = const(12)  # counter u32 + 8 bytes of MAC (common/auth.py; private: no other module reads it)
MAX_BODY = const(HEADER + MAX_PAYLOAD + 2)
MAX_WIRE = const(MAX_BODY + 3)  # COBS adds one byte (bodies are shorter than 254), plus the two delimiters
MAX_WIRE_AUTH = const(MAX_WIRE + _AUTH_TRAILER)
_MAX_COBS = const(MAX_BODY + 1)  # the most bytes a valid frame has between its delimiters
PAYLOAD_AT = const(2 + HEADER)  # where encode() builds the payload in its output buffer

# The CRC's byte table (reflected polynomial 0x8408: entry i is i shifted out through eight rounds), split into
# its low and high bytes. As bytes constants they stay in flash under ROMFS, where an array("H") built at import
# took 512 bytes of RAM; keeping the CRC as two byte-wide halves (lo, hi) costs no more per byte than the 16-bit
# table did and leaves its two bytes ready to store. tests/firmware/test_frame.py recomputes both tables.
_CRC_LO = (  # low bytes
    b"\x00\x89\x12\x9b\x24\xad\x36\xbf\x48\xc1\x5a\xd3\x6c\xe5\x7e\xf7"
    b"\x81\x08\x93\x1a\xa5\x2c\xb7\x3e\xc9\x40\xdb\x52\xed\x64\xff\x76"
    b"\x02\x8b\x10\x99\x26\xaf\x34\xbd\x4a\xc3\x58\xd1\x6e\xe7\x7c\xf5"
    b"\x83\x0a\x91\x18\xa7\x2e\xb5\x3c\xcb\x42\xd9\x50\xef\x66\xfd\x74"
    b"\x04\x8d\x16\x9f\x20\xa9\x32\xbb\x4c\xc5\x5e\xd7\x68\xe1\x7a\xf3"
    b"\x85\x0c\x97\x1e\xa1\x28\xb3\x3a\xcd\x44\xdf\x56\xe9\x60\xfb\x72"
    b"\x06\x8f\x14\x9d\x22\xab\x30\xb9\x4e\xc7\x5c\xd5\x6a\xe3\x78\xf1"
    b"\x87\x0e\x95\x1c\xa3\x2a\xb1\x38\xcf\x46\xdd\x54\xeb\x62\xf9\x70"
    b"\x08\x81\x1a\x93\x2c\xa5\x3e\xb7\x40\xc9\x52\xdb\x64\xed\x76\xff"
    b"\x89\x00\x9b\x12\xad\x24\xbf\x36\xc1\x48\xd3\x5a\xe5\x6c\xf7\x7e"
    b"\x0a\x83\x18\x91\x2e\xa7\x3c\xb5\x42\xcb\x50\xd9\x66\xef\x74\xfd"
    b"\x8b\x02\x99\x10\xaf\x26\xbd\x34\xc3\x4a\xd1\x58\xe7\x6e\xf5\x7c"
    b"\x0c\x85\x1e\x97\x28\xa1\x3a\xb3\x44\xcd\x56\xdf\x60\xe9\x72\xfb"
    b"\x8d\x04\x9f\x16\xa9\x20\xbb\x32\xc5\x4c\xd7\x5e\xe1\x68\xf3\x7a"
    b"\x0e\x87\x1c\x95\x2a\xa3\x38\xb1\x46\xcf\x54\xdd\x62\xeb\x70\xf9"
    b"\x8f\x06\x9d\x14\xab\x22\xb9\x30\xc7\x4e\xd5\x5c\xe3\x6a\xf1\x78"
)
_CRC_HI = (  # high bytes
    b"\x00\x11\x23\x32\x46\x57\x65\x74\x8c\x9d\xaf\xbe\xca\xdb\xe9\xf8"
    b"\x10\x01\x33\x22\x56\x47\x75\x64\x9c\x8d\xbf\xae\xda\xcb\xf9\xe8"
    b"\x21\x30\x02\x13\x67\x76\x44\x55\xad\xbc\x8e\x9f\xeb\xfa\xc8\xd9"
    b"\x31\x20\x12\x03\x77\x66\x54\x45\xbd\xac\x9e\x8f\xfb\xea\xd8\xc9"
    b"\x42\x53\x61\x70\x04\x15\x27\x36\xce\xdf\xed\xfc\x88\x99\xab\xba"
    b"\x52\x43\x71\x60\x14\x05\x37\x26\xde\xcf\xfd\xec\x98\x89\xbb\xaa"
    b"\x63\x72\x40\x51\x25\x34\x06\x17\xef\xfe\xcc\xdd\xa9\xb8\x8a\x9b"
    b"\x73\x62\x50\x41\x35\x24\x16\x07\xff\xee\xdc\xcd\xb9\xa8\x9a\x8b"
    b"\x84\x95\xa7\xb6\xc2\xd3\xe1\xf0\x08\x19\x2b\x3a\x4e\x5f\x6d\x7c"
    b"\x94\x85\xb7\xa6\xd2\xc3\xf1\xe0\x18\x09\x3b\x2a\x5e\x4f\x7d\x6c"
    b"\xa5\xb4\x86\x97\xe3\xf2\xc0\xd1\x29\x38\x0a\x1b\x6f\x7e\x4c\x5d"
    b"\xb5\xa4\x96\x87\xf3\xe2\xd0\xc1\x39\x28\x1a\x0b\x7f\x6e\x5c\x4d"
    b"\xc6\xd7\xe5\xf4\x80\x91\xa3\xb2\x4a\x5b\x69\x78\x0c\x1d\x2f\x3e"
    b"\xd6\xc7\xf5\xe4\x90\x81\xb3\xa2\x5a\x4b\x79\x68\x1c\x0d\x3f\x2e"
    b"\xe7\xf6\xc4\xd5\xa1\xb0\x82\x93\x6b\x7a\x48\x59\x2d\x3c\x0e\x1f"
    b"\xf7\xe6\xd4\xc5\xb1\xa0\x92\x83\x7b\x6a\x58\x49\x3d\x2c\x1e\x0f"
)


def crc16(data):
    """CRC-16/MCRF4XX (poly 0x1021 reflected, init 0xFFFF, no final XOR) of data (the settings file, the host's
    layout texts; frames run the same loop inline)."""
    lo_t = _CRC_LO
    hi_t = _CRC_HI
    lo = 0xFF
    hi = 0xFF
    for i in range(len(data)):
        j = lo ^ data[i]
        lo = hi ^ lo_t[j]
        hi = hi_t[j]
    return lo | hi << 8


def encode(msg_id, seq, payload, n, schema, out, flags, tail):
    """Frame payload[0:n] into out (a bytearray of MAX_WIRE or more): 0x00 | COBS(body) | 0x00. Returns the length.
    payload None: it is already in place at out[PAYLOAD_AT:] (what Encoder does: struct.pack_into there, no copy).
    tail: bytes already in place after the payload that the CRC covers too (an authenticated frame's trailer).
    Allocation-free, and Python work per zero byte of the body rather than per byte (find() runs in C): the body is
    built at out[2:], so COBS only has to turn each 0x00 into the distance to the next one, and add out[1]."""
    b = 2
    out[b] = (VERSION << 4) | flags
    out[b + 1] = msg_id
    out[b + 2] = seq & 0xFF
    out[b + 3] = n
    if payload is not None:
        for i in range(n):
            out[PAYLOAD_AT + i] = payload[i]
    end = PAYLOAD_AT + n + tail
    # the CRC over the body, then over the schema byte (crc16() inline: a call costs the board more than a byte)
    lo_t = _CRC_LO
    hi_t = _CRC_HI
    lo = 0xFF
    hi = 0xFF
    for i in range(b, end):
        j = lo ^ out[i]
        lo = hi ^ lo_t[j]
        hi = hi_t[j]
    j = lo ^ schema
    out[end] = hi ^ lo_t[j]
    out[end + 1] = hi_t[j]
    end += 2
    # COBS: bodies are shorter than 254 bytes, so there is no 255-code block and no byte moves
    out[0] = 0
    code_at = 1
    j = out.find(b"\x00", b, end)
    while j >= 0:
        out[code_at] = j - code_at
        code_at = j
        j = out.find(b"\x00", j + 1, end)
    out[code_at] = end - code_at
    out[end] = 0
    return end + 1


class Parser:
    """Bytes in, in any chunks; each valid frame calls on_frame(msg_id, seq, flags, body, n), with the payload at
    body[4:4+n] (a view, valid only during the call). Counts every kind of rejection; never raises, never grows.
    The board reads with pump() (one byte at a time: the ESP8266's UART.readinto waits for a 1 ms gap after the last
    byte when asked for more than it has); the host feeds whole chunks with feed()."""

    def __init__(self, on_frame, schemas, sizes, auth=False):
        """auth: frames may carry FLAG_AUTH and its trailer (the host link; on_frame checks it). Elsewhere such a
        frame is refused as an unknown flag."""
        self.on_frame = on_frame
        self._schemas = schemas  # bytes/bytearray of 256: schema byte per msg_id
        self._sizes = sizes  # bytes/bytearray of 256: payload length per msg_id, 255 = unknown id
        self._flags = FLAG_ACK_REQ | FLAG_AUTH if auth else FLAG_ACK_REQ  # the flag bits this link knows
        self._acc = bytearray(_MAX_COBS + _AUTH_TRAILER if auth else _MAX_COBS)  # COBS bytes of the frame being
        # received, decoded in place
        self._body = memoryview(self._acc)[1:]  # the decoded body: the first code byte is dropped
        self._n = 0
        self._skip = False  # overflowed: discard until the next delimiter
        self.frames = 0
        self.overflow = 0  # frames longer than the buffer
        self.cobs_err = 0
        self.bad_version = 0  # version or unknown flag bits
        self.unknown_id = 0
        self.bad_len = 0
        self.crc_err = 0

    def rejected(self):
        return self.overflow + self.cobs_err + self.bad_version + self.unknown_id + self.bad_len + self.crc_err

    def pump(self, readinto, one, limit, one_frame):
        """Read up to `limit` bytes with readinto(one, 1) (one: a bytearray(1)) until it returns nothing, or, with
        one_frame, until a frame has been handled (that frame's handling is then the caller's pass, and its next
        pass reads on). Returns the bytes read, or `limit` or more when it may have stopped short of what is waiting
        (at the limit, or at a frame): less than `limit` means the source is empty. Allocation-free."""
        acc = self._acc
        cap = len(acc)
        m = self._n
        k = 0
        while k < limit and readinto(one, 1):
            k += 1
            b = one[0]
            if b:
                if m < cap:
                    acc[m] = b
                    m += 1
                elif not self._skip:
                    self._skip = True
                    self.overflow += 1
            else:
                if m and not self._skip:
                    self._n = m
                    try:
                        self._frame()
                    except Exception:  # a parser bug must never stop the caller: count it as a bad frame
                        self.cobs_err += 1
                    if one_frame:
                        self._n = 0
                        self._skip = False
                        return k + limit
                m = 0
                self._skip = False
        self._n = m
        return k

    def feed(self, data, n=None):
        """data: bytes or bytearray (MicroPython's memoryview has no find); n: how many of its bytes (default all).
        Delimiters are found with find(); bytes are copied one by one (slicing would allocate a copy every call)."""
        n = len(data) if n is None else n
        i = 0
        acc = self._acc
        cap = len(acc)
        while i < n:
            j = data.find(b"\x00", i, n)
            stop = n if j < 0 else j
            if not self._skip:
                m = self._n
                if m + stop - i > cap:
                    self._skip = True
                    self.overflow += 1
                else:
                    for q in range(i, stop):
                        acc[m] = data[q]
                        m += 1
                    self._n = m
            if j < 0:
                return
            if self._n and not self._skip:
                try:
                    self._frame()
                except Exception:  # as in pump()
                    self.cobs_err += 1
            self._n = 0
            self._skip = False
            i = j + 1

    def _frame(self):
        acc = self._acc
        n = self._n
        # COBS in place: follow the chain of code bytes; each one after the first stands for a 0x00 of the body.
        # A valid body is shorter than 254 bytes, so a 255 code (a block without its 0x00) never fits in n.
        q = acc[0]
        while q < n:
            code = acc[q]
            acc[q] = 0
            q += code
        if q > n:
            self.cobs_err += 1
            return
        w = n - 1  # body bytes, at acc[1:n]
        if w < HEADER + 2:
            self.bad_len += 1
            return
        vf = acc[1]
        if vf >> 4 != VERSION or vf & 0x0F & ~self._flags:
            self.bad_version += 1
            return
        msg_id = acc[2]
        size = self._sizes[msg_id]
        if size == 255:
            self.unknown_id += 1
            return
        end = 1 + HEADER + size
        if vf & FLAG_AUTH:
            end += _AUTH_TRAILER
        if acc[4] != size or w != end + 1:
            self.bad_len += 1
            return
        lo_t = _CRC_LO  # crc16() inline, as in encode()
        hi_t = _CRC_HI
        lo = 0xFF
        hi = 0xFF
        for i in range(1, end):
            j = lo ^ acc[i]
            lo = hi ^ lo_t[j]
            hi = hi_t[j]
        j = lo ^ self._schemas[msg_id]
        if acc[end] != hi ^ lo_t[j] or acc[end + 1] != hi_t[j]:
            self.crc_err += 1
            return
        self.frames += 1
        self.on_frame(msg_id, acc[3], vf & 0x0F, self._body, size)
