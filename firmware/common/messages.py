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

# id: struct format (little-endian) and schema byte. The schema byte is the CRC fold of "NAME format fields"; the
# names and field names live with the host tools (ddr.protocol), which recompute every byte in a test, so the board
# carries only what it executes (RAM is the ESP8266's scarcest resource).
_TABLE = (
    (HEARTBEAT, "<IBBB", 240),
    (SET_SPEED, "<hhH", 66),
    (SET_GAINS, "<Biii", 247),
    (GET_GAINS, "<B", 87),
    (GAINS, "<Biii", 109),
    (SET_CONFIG, "<BBBBBHHH", 35),
    (GET_CONFIG, "<B", 239),
    (CONFIG, "<BBBBBHHH", 191),
    (SET_DUTY, "<hhH", 79),
    (TELEMETRY, "<IhhhhiihhBB", 146),
    (ACK, "<BBB", 76),
    (ERROR, "<BHH", 154),
    (LINK_STATS, "<HHHHHHHH", 101),
    (SET_MODE, "<BB", 58),
    (ESTOP, "<B", 111),
)

# ACK results
OK = 0
BAD_ARG = 1
BAD_STATE = 2
UNSUPPORTED = 3
BUSY = 4

# modes (HEARTBEAT.mode, TELEMETRY.mode, SET_MODE.mode)
DISARMED = 0
ARMED = 1
BENCH = 2
FAILSAFE = 3
ESTOPPED = 4
MODE_NAMES = ("DISARMED", "ARMED", "BENCH", "FAILSAFE", "ESTOP")

# status / telemetry flag bits
FLAG_CONFIG_DEFAULTS = 0x01  # the stored configuration was missing or corrupt: running on defaults
FLAG_STALE_COMMAND = 0x02  # the speed command timed out: ramping to zero
FLAG_LINK_LOST = 0x04  # no valid frame for the link timeout: motors off
FLAG_SATURATED = 0x08  # a wheel's PI output is at its limit
FLAG_MISSED_EDGES = 0x10  # the decoder has counted impossible transitions

SCHEMAS = bytearray(256)
SIZES = bytearray(b"\xff" * 256)  # payload length per id, 255 = unknown id
FORMATS = {}
for _row in _TABLE:
    FORMATS[_row[0]] = _row[1]
    SIZES[_row[0]] = struct.calcsize(_row[1])
    SCHEMAS[_row[0]] = _row[2]
del _row


def pack_into(msg_id, buf, *values):
    """Payload of msg_id into buf (a bytearray of frame.MAX_PAYLOAD); returns its length."""
    struct.pack_into(FORMATS[msg_id], buf, 0, *values)
    return SIZES[msg_id]


def unpack(msg_id, body):
    """Payload values of a frame's body as delivered by frame.Parser."""
    return struct.unpack_from(FORMATS[msg_id], body, frame.HEADER)


class Encoder:
    """One sender: its sequence counter and preallocated buffers. encode() returns a memoryview of the wire bytes,
    valid until the next call. The allocation-free way (the slave's telemetry): struct.pack_into the payload into
    `payload` yourself, then finish(msg_id)."""

    def __init__(self):
        self.seq = 0
        self._out = bytearray(frame.MAX_WIRE)
        self._view = memoryview(self._out)
        # the payload is packed straight into its place in the frame, so encoding copies nothing
        self.payload = self._view[frame.PAYLOAD_AT:frame.PAYLOAD_AT + frame.MAX_PAYLOAD]
        self._views = {}  # wire length -> a view of the buffer: made once per length, as slicing allocates

    def finish(self, msg_id, flags=0):
        w = frame.encode(msg_id, self.seq, None, SIZES[msg_id], SCHEMAS[msg_id], self._out, flags)
        self.seq = (self.seq + 1) & 0xFF
        v = self._views.get(w)
        if v is None:  # a message's wire length is fixed (size + 9), so this happens once per message type
            v = self._views[w] = self._view[:w]
        return v

    def encode(self, msg_id, values, flags=0):
        pack_into(msg_id, self.payload, *values)
        return self.finish(msg_id, flags)


def i16(buf, off):
    """A little-endian int16 from buf, without the tuple struct.unpack_from would allocate."""
    v = buf[off] | (buf[off + 1] << 8)
    return v - 0x10000 if v & 0x8000 else v


def u16(buf, off):
    return buf[off] | (buf[off + 1] << 8)
