# Framing for every link: CRC-16/MCRF4XX with a per-message schema byte, COBS between 0x00 delimiters, and a
# parser with a fixed buffer that never raises and resyncs at the next 0x00 (docs/protocol.md, byte by byte).
#
# Body before COBS: ver_flags u8 | msg_id u8 | seq u8 | len u8 | payload (len) | crc u16 LE, the CRC taken over
# everything before it plus the message's schema byte, so two builds that disagree on a layout reject each other.
# Shared by the firmware and the host tools (imported, never copied); runs under CPython and MicroPython.
from array import array

VERSION = 1
FLAG_ACK_REQ = 0x01
FLAG_AUTH = 0x02  # reserved for the host link's authentication; not accepted on this build
_KNOWN_FLAGS = FLAG_ACK_REQ
HEADER = 4
MAX_PAYLOAD = 32
MAX_BODY = HEADER + MAX_PAYLOAD + 2
MAX_WIRE = MAX_BODY + 3  # COBS adds one byte (bodies are shorter than 254), plus the two delimiters
_MAX_COBS = MAX_BODY + 1  # the most bytes a valid frame has between its delimiters


def _table():
    t = array("H", [0] * 256)
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        t[i] = crc
    return t


_CRC_TABLE = _table()


def crc16(data, start=0, end=None, crc=0xFFFF):
    """CRC-16/MCRF4XX (poly 0x1021 reflected, init 0xFFFF, no final XOR) of data[start:end]."""
    t = _CRC_TABLE
    for i in range(start, len(data) if end is None else end):
        crc = (crc >> 8) ^ t[(crc ^ data[i]) & 0xFF]
    return crc


def schema_byte(text):
    """The schema byte of a message from its layout text (MAVLink's CRC_EXTRA fold)."""
    c = crc16(text.encode())
    return (c & 0xFF) ^ (c >> 8)


def encode(msg_id, seq, payload, n, schema, out, flags=0):
    """Frame payload[0:n] into out (a bytearray of MAX_WIRE or more): 0x00 | COBS(body) | 0x00. Returns the length.
    Allocation-free: the body is built at out[2:], then COBS-encoded forwards into out[1:] in place."""
    body = 2  # the body sits one byte ahead of where its COBS form goes
    out[body] = (VERSION << 4) | flags
    out[body + 1] = msg_id
    out[body + 2] = seq & 0xFF
    out[body + 3] = n
    for i in range(n):
        out[body + HEADER + i] = payload[i]
    end = body + HEADER + n
    crc = crc16(out, body, end)
    crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ schema) & 0xFF]
    out[end] = crc & 0xFF
    out[end + 1] = crc >> 8
    end += 2
    # COBS in place: each code byte goes where the byte before its block was; blocks shift back by one
    out[0] = 0
    code_at = 1
    w = 2
    r = body
    code = 1
    while r < end:
        b = out[r]
        r += 1
        if b == 0:
            out[code_at] = code
            code_at = w
            w += 1
            code = 1
        else:
            out[w] = b
            w += 1
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at = w
                w += 1
                code = 1
    out[code_at] = code
    out[w] = 0
    return w + 1


class Parser:
    """Feed it bytes in any chunks; each valid frame calls on_frame(msg_id, seq, flags, body, n), with the payload
    at body[4:4+n] (valid only during the call). Counts every kind of rejection; never raises, never grows."""

    def __init__(self, on_frame, schemas, sizes):
        self.on_frame = on_frame
        self._schemas = schemas  # bytes/bytearray of 256: schema byte per msg_id
        self._sizes = sizes  # bytes/bytearray of 256: payload length per msg_id, 255 = unknown id
        self._acc = bytearray(_MAX_COBS)  # COBS bytes of the frame being received: decodes to MAX_BODY at most
        self._n = 0
        self._skip = False  # overflowed: discard until the next delimiter
        self._body = bytearray(MAX_BODY + 1)
        self.frames = 0
        self.overflow = 0  # frames longer than the buffer
        self.cobs_err = 0
        self.bad_version = 0  # version or unknown flag bits
        self.unknown_id = 0
        self.bad_len = 0
        self.crc_err = 0

    def rejected(self):
        return self.overflow + self.cobs_err + self.bad_version + self.unknown_id + self.bad_len + self.crc_err

    def feed(self, data, n=None):
        """data: bytes or bytearray (MicroPython's memoryview has no find); n: how many of its bytes (default all).
        Allocation-free: delimiters are found with find(), bytes are copied one by one (a frame is < 40 bytes;
        slicing would allocate a copy every call, and allocations mean GC pauses that cost encoder counts)."""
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
                except Exception:  # a parser bug must never stop the caller: count it as a bad frame
                    self.cobs_err += 1
            self._n = 0
            self._skip = False
            i = j + 1

    def _frame(self):
        acc = self._acc
        n = self._n
        body = self._body
        r = 0
        w = 0
        while r < n:
            code = acc[r]
            r += 1
            end = r + code - 1
            if code == 0 or end > n:
                self.cobs_err += 1
                return
            for q in range(r, end):
                body[w] = acc[q]
                w += 1
            r = end
            if code != 0xFF and r < n:
                body[w] = 0
                w += 1
        if w < HEADER + 2:
            self.bad_len += 1
            return
        vf = body[0]
        if vf >> 4 != VERSION or vf & 0x0F & ~_KNOWN_FLAGS:
            self.bad_version += 1
            return
        msg_id = body[1]
        size = self._sizes[msg_id]
        if size == 255:
            self.unknown_id += 1
            return
        if body[3] != size or w != HEADER + size + 2:
            self.bad_len += 1
            return
        end = HEADER + size
        crc = crc16(body, 0, end)
        crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ self._schemas[msg_id]) & 0xFF]
        if body[end] != crc & 0xFF or body[end + 1] != crc >> 8:
            self.crc_err += 1
            return
        self.frames += 1
        self.on_frame(msg_id, body[2], vf & 0x0F, body, size)
