# The messages of the wire protocol: ids, payload layouts (little-endian, fixed point), schema bytes, pack/unpack.
#
# Units on the wire: wheel speeds in 0.01 rad/s (i16), duty -1023..1023 (i16), gains x 10^-4 (i32), times in ms.
# docs/protocol.md specifies every field; the layout text below is also what each schema byte is computed from.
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

# id: (name, struct format, field names)
LAYOUTS = {
    HEARTBEAT: ("HEARTBEAT", "IBBB", "uptime_ms mode status last_err"),
    SET_SPEED: ("SET_SPEED", "hhH", "left_crad_s right_crad_s ttl_ms"),
    SET_GAINS: ("SET_GAINS", "Biii", "side kp_e4 ki_e4 awc_e4"),
    GET_GAINS: ("GET_GAINS", "B", "side"),
    GAINS: ("GAINS", "Biii", "side kp_e4 ki_e4 awc_e4"),
    SET_CONFIG: ("SET_CONFIG", "BBBBBHHH", "decode estimator ma_window loop_hz awc pll_bw_dr_s duty_limit deadzone"),
    GET_CONFIG: ("GET_CONFIG", "B", "reserved"),
    CONFIG: ("CONFIG", "BBBBBHHH", "decode estimator ma_window loop_hz awc pll_bw_dr_s duty_limit deadzone"),
    SET_DUTY: ("SET_DUTY", "hhH", "left_duty right_duty ttl_ms"),
    TELEMETRY: ("TELEMETRY", "IhhhhiihhBB",
                "t_ms sp_l_crad_s sp_r_crad_s w_l_crad_s w_r_crad_s count_l count_r duty_l duty_r mode flags"),
    ACK: ("ACK", "BBB", "acked_id acked_seq result"),
    ERROR: ("ERROR", "BHH", "code detail count"),
    LINK_STATS: ("LINK_STATS", "HHHHHHHH", "frames crc_err cobs_err overflow bad_len unknown_id seq_gap uart_overrun"),
    SET_MODE: ("SET_MODE", "BB", "mode clear_estop"),
    ESTOP: ("ESTOP", "B", "reason"),
}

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
SIZES = bytearray(b"\xff" * 256)
FORMATS = {}
for _id in LAYOUTS:
    _name, _fmt, _fields = LAYOUTS[_id]
    FORMATS[_id] = "<" + _fmt
    SIZES[_id] = struct.calcsize("<" + _fmt)
    SCHEMAS[_id] = frame.schema_byte(_name + " " + _fmt + " " + _fields)


def pack_into(msg_id, buf, *values):
    """Payload of msg_id into buf (a bytearray of frame.MAX_PAYLOAD); returns its length."""
    struct.pack_into(FORMATS[msg_id], buf, 0, *values)
    return SIZES[msg_id]


def unpack(msg_id, body):
    """Payload values of a frame's body as delivered by frame.Parser."""
    return struct.unpack_from(FORMATS[msg_id], body, frame.HEADER)


class Encoder:
    """One sender: its sequence counter and preallocated buffers. frame_of() returns a memoryview of the wire bytes,
    valid until the next call."""

    def __init__(self):
        self.seq = 0
        self._payload = bytearray(frame.MAX_PAYLOAD)
        self._out = bytearray(frame.MAX_WIRE)
        self._view = memoryview(self._out)

    def encode(self, msg_id, values, flags=0):
        n = pack_into(msg_id, self._payload, *values)
        w = frame.encode(msg_id, self.seq, self._payload, n, SCHEMAS[msg_id], self._out, flags)
        self.seq = (self.seq + 1) & 0xFF
        return self._view[:w]
