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
PAYLOAD_AT = 2 + HEADER  # where encode() builds the payload in its output buffer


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
    payload None: it is already in place at out[PAYLOAD_AT:] (what Encoder does: struct.pack_into there, no copy).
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
    end = PAYLOAD_AT + n
    crc = crc16(out, b, end)
    crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ schema) & 0xFF]
    out[end] = crc & 0xFF
    out[end + 1] = crc >> 8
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

    def __init__(self, on_frame, schemas, sizes):
        self.on_frame = on_frame
        self._schemas = schemas  # bytes/bytearray of 256: schema byte per msg_id
        self._sizes = sizes  # bytes/bytearray of 256: payload length per msg_id, 255 = unknown id
        self._acc = bytearray(_MAX_COBS)  # COBS bytes of the frame being received, decoded in place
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

    def pump(self, readinto, one, limit):
        """Read up to `limit` bytes with readinto(one, 1) (one: a bytearray(1)) until it returns nothing; frames
        are handled as their delimiter arrives. Returns the number of bytes read. Allocation-free."""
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
                    self._end()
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
                self._end()
            self._n = 0
            self._skip = False
            i = j + 1

    def _end(self):
        try:
            self._frame()
        except Exception:  # a parser bug must never stop the caller: count it as a bad frame
            self.cobs_err += 1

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
        if vf >> 4 != VERSION or vf & 0x0F & ~_KNOWN_FLAGS:
            self.bad_version += 1
            return
        msg_id = acc[2]
        size = self._sizes[msg_id]
        if size == 255:
            self.unknown_id += 1
            return
        if acc[4] != size or w != HEADER + size + 2:
            self.bad_len += 1
            return
        end = 1 + HEADER + size
        crc = crc16(acc, 1, end)
        crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ self._schemas[msg_id]) & 0xFF]
        if acc[end] != crc & 0xFF or acc[end + 1] != crc >> 8:
            self.crc_err += 1
            return
        self.frames += 1
        self.on_frame(msg_id, acc[3], vf & 0x0F, self._body, size)
