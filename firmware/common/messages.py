# The messages of the wire protocol: ids, payload layouts (little-endian, fixed point), schema bytes, pack/unpack.
#
# Units on the wire: wheel speeds in 0.01 rad/s (i16), duty -1023..1023 (i16), gains x 10^-4 (i32), times in ms.
# docs/protocol.md specifies every field.
import struct

from common import frame

HEARTBEAT = 0x01
SET_SPEED = 0x10
SET_GAINS = 0x11
GET_GAINS = 0x12
GAINS = 0x13
SET_CONFIG = 0x14
GET_CONFIG = 0x15
CONFIG = 0x16
SET_DUTY = 0x17
TELEMETRY = 0x20
ACK = 0x30
ERROR = 0x31
LINK_STATS = 0x32
SET_MODE = 0x40
ESTOP = 0x41

# id: struct format (little-endian). Names and field names live with the host tools (ddr.protocol), so the board
# carries only what it executes (RAM is the ESP8266's scarcest resource). The host link's own messages (host <->
# master) are in common/host_messages.py, which the slave never imports; SIZES and SCHEMAS cover both (they stay in
# flash), UART_SIZES only these.
FORMATS = {
    HEARTBEAT: "<IBBB",
    SET_SPEED: "<hhH",
    SET_GAINS: "<Biii",
    GET_GAINS: "<B",
    GAINS: "<Biii",
    SET_CONFIG: "<BBBBBHHH",
    GET_CONFIG: "<B",
    CONFIG: "<BBBBBHHH",
    SET_DUTY: "<hhH",
    TELEMETRY: "<IhhhhiihhBB",
    ACK: "<BBB",
    ERROR: "<BHH",
    LINK_STATS: "<HHHHHHHH",
    SET_MODE: "<BB",
    ESTOP: "<B",
}

# ACK results
OK = 0
BAD_ARG = 1
BAD_STATE = 2
UNSUPPORTED = 3
# (4 BUSY, 5 AUTH and 6 NO_REPLY are the host link's: common/host_messages.py)

# modes (HEARTBEAT.mode, TELEMETRY.mode, SET_MODE.mode)
DISARMED = 0
ARMED = 1
BENCH = 2
FAILSAFE = 3
ESTOPPED = 4
# (their names are the host's: ddr.protocol.SLAVE_MODES)

# status / telemetry flag bits
FLAG_CONFIG_DEFAULTS = 0x01  # the stored configuration was missing or corrupt: running on defaults
FLAG_STALE_COMMAND = 0x02  # the speed command timed out: ramping to zero
FLAG_LINK_LOST = 0x04  # no valid frame for the link timeout: motors off
FLAG_SATURATED = 0x08  # a wheel's PI output is at its limit
FLAG_MISSED_EDGES = 0x10  # the decoder has counted impossible transitions

# Lookup tables indexed by msg_id, as bytes constants: under ROMFS they stay in flash (bytearrays built at import
# would take 512 bytes of RAM). tests/properties/test_protocol_properties.py recomputes every entry: each size from
# FORMATS, each schema byte as the CRC fold of ddr.protocol's "NAME format fields" text.
SIZES = (  # payload length per id, 255 = unknown id
    b"\xff\x07\x0b\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x00..0x0F
    b"\x06\x0d\x01\x0d\x0b\x01\x0b\x06\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x10..0x1F
    b"\x1a\x1f\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x20..0x2F
    b"\x03\x05\x10\x12\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x30..0x3F
    b"\x02\x01\x01\x01\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x40..0x4F
    b"\x0b\x03\x1b\x04\x06\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x50..0x5F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x60..0x6F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x70..0x7F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x80..0x8F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x90..0x9F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xA0..0xAF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xB0..0xBF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xC0..0xCF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xD0..0xDF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xE0..0xEF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xF0..0xFF
)
UART_SIZES = (  # the UART link's: the host link's ids are unknown there (255)
    b"\xff\x07\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x00..0x0F
    b"\x06\x0d\x01\x0d\x0b\x01\x0b\x06\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x10..0x1F
    b"\x1a\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x20..0x2F
    b"\x03\x05\x10\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x30..0x3F
    b"\x02\x01\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x40..0x4F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x50..0x5F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x60..0x6F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x70..0x7F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x80..0x8F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0x90..0x9F
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xA0..0xAF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xB0..0xBF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xC0..0xCF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xD0..0xDF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xE0..0xEF
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff"  # ids 0xF0..0xFF
)
SCHEMAS = (  # schema byte per id (0: unknown id)
    b"\x00\xf0\x9c\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x00..0x0F
    b"\x42\xf7\x57\x6d\x23\xef\xbf\x4f\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x10..0x1F
    b"\x92\x3f\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x20..0x2F
    b"\x4c\x9a\x65\xb4\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x30..0x3F
    b"\x3a\x6f\x7a\x0a\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x40..0x4F
    b"\xb3\x3e\x91\x8f\x19\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x50..0x5F
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x60..0x6F
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x70..0x7F
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x80..0x8F
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0x90..0x9F
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0xA0..0xAF
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0xB0..0xBF
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0xC0..0xCF
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0xD0..0xDF
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0xE0..0xEF
    b"\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"  # ids 0xF0..0xFF
)


def unpack(msg_id, body):
    """Payload values of a frame's body as delivered by frame.Parser."""
    return struct.unpack_from(FORMATS[msg_id], body, frame.HEADER)


class Encoder:
    """One sender: its sequence counter and preallocated buffers. The boards send with send(stream, ...): the frame
    goes from this buffer to the stream's write(buf, n) (a UART's or a socket's), with no view of it made. The
    allocation-free way (the slave's telemetry): struct.pack_into the payload into `payload` yourself, then send it
    with values None. The host tools' way: encode() returns a memoryview of the wire bytes, valid until the next
    call."""

    def __init__(self):
        self.seq = 0
        self._out = bytearray(frame.MAX_WIRE)
        # the payload is packed straight into its place in the frame, so encoding copies nothing
        self.payload = memoryview(self._out)[frame.PAYLOAD_AT:frame.PAYLOAD_AT + frame.MAX_PAYLOAD]
        self._views = None  # (finish's: wire length -> a view of the buffer, made once per length)

    def send(self, stream, msg_id, values, flags):
        """Frame msg_id (its `values` packed first, or None: `payload` holds them) and write it to `stream`. Returns
        True when the stream took the whole frame."""
        if values is not None:
            struct.pack_into(FORMATS[msg_id], self.payload, 0, *values)
        n = frame.encode(msg_id, self.seq, None, SIZES[msg_id], SCHEMAS[msg_id], self._out, flags, 0)
        self.seq = (self.seq + 1) & 0xFF
        return stream.write(self._out, n) == n

    def finish(self, msg_id, flags=0):
        w = frame.encode(msg_id, self.seq, None, SIZES[msg_id], SCHEMAS[msg_id], self._out, flags, 0)
        self.seq = (self.seq + 1) & 0xFF
        views = self._views
        if views is None:
            views = self._views = {}
        v = views.get(w)
        if v is None:  # a message's wire length is fixed (size + 9), so this happens once per message type
            v = views[w] = memoryview(self._out)[:w]
        return v

    def encode(self, msg_id, values, flags=0):
        struct.pack_into(FORMATS[msg_id], self.payload, 0, *values)
        return self.finish(msg_id, flags)


def i16(buf, off):
    """A little-endian int16 from buf, without the tuple struct.unpack_from would allocate."""
    v = buf[off] | (buf[off + 1] << 8)
    return v - 0x10000 if v & 0x8000 else v


def u16(buf, off):
    return buf[off] | (buf[off + 1] << 8)
