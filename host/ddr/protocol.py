# The protocol's names for people: message and field names per id, and the layout text each schema byte is the
# CRC fold of. The board's common.messages carries only formats and schema bytes; tests recompute those from here.
import struct

from common import frame
from common import host_messages as H
from common import messages as M

# id: (name, field names in wire order)
NAMES = {
    M.HEARTBEAT: ("HEARTBEAT", "uptime_ms mode status last_err"),
    H.HELLO: ("HELLO", "nonce_a nonce_b has_key controlled max_rate_hz"),
    M.SET_SPEED: ("SET_SPEED", "left_crad_s right_crad_s ttl_ms"),
    M.SET_GAINS: ("SET_GAINS", "side kp_e4 ki_e4 awc_e4"),
    M.GET_GAINS: ("GET_GAINS", "side"),
    M.GAINS: ("GAINS", "side kp_e4 ki_e4 awc_e4"),
    M.SET_CONFIG: ("SET_CONFIG", "decode estimator ma_window loop_hz awc pll_bw_dr_s duty_limit deadzone"),
    M.GET_CONFIG: ("GET_CONFIG", "reserved"),
    M.CONFIG: ("CONFIG", "decode estimator ma_window loop_hz awc pll_bw_dr_s duty_limit deadzone"),
    M.SET_DUTY: ("SET_DUTY", "left_duty right_duty ttl_ms"),
    M.TELEMETRY: ("TELEMETRY",
                  "t_ms sp_l_crad_s sp_r_crad_s w_l_crad_s w_r_crad_s count_l count_r duty_l duty_r mode flags"),
    H.POSE: ("POSE", "t_ms x_mm y_mm theta_mrad sp_l_crad_s sp_r_crad_s w_l_crad_s w_r_crad_s duty_l duty_r "
                     "mode fault leg legs goals_done"),
    M.ACK: ("ACK", "acked_id acked_seq result"),
    M.ERROR: ("ERROR", "code detail count"),
    M.LINK_STATS: ("LINK_STATS", "frames crc_err cobs_err overflow bad_len unknown_id seq_gap uart_overrun"),
    H.HOST_STATS: ("HOST_STATS", "slave_lost slave_rejected slave_reboots host_frames bad_mac stale no_auth "
                                 "tx_dropped clients controlled"),
    M.SET_MODE: ("SET_MODE", "mode clear_estop"),
    M.ESTOP: ("ESTOP", "reason"),
    H.STOP: ("STOP", "reason"),
    H.STREAM: ("STREAM", "rate_hz"),
    H.GOTO: ("GOTO", "x_mm y_mm heading_mrad use_heading"),
    H.PATH_BEGIN: ("PATH_BEGIN", "count kind"),
    H.PATH_POINTS: ("PATH_POINTS", "index n x0_mm y0_mm x1_mm y1_mm x2_mm y2_mm"),
    H.PATH_GO: ("PATH_GO", "count crc"),
    H.CURVE: ("CURVE", "kind legs size_mm corner_deg rounded"),
}
RESULTS = ("OK", "BAD_ARG", "BAD_STATE", "UNSUPPORTED", "BUSY", "AUTH", "NO_REPLY")
# the slave's modes (common/messages.py's numbers), the master's modes and fault reasons (master/node.py's numbers: the board carries only those)
SLAVE_MODES = ("DISARMED", "ARMED", "BENCH", "FAILSAFE", "ESTOP")
MASTER_MODES = ("BOOT", "IDLE", "ARMED", "RUNNING", "FAULT", "ESTOP")
MASTER_FAULTS = ("none", "slave lost", "slave failsafe", "slave estop", "slave reset", "refused", "no ack", "crash",
                 "stuck")


FORMATS = {**M.FORMATS, **H.FORMATS}  # both links' messages: the host speaks to both


def unpack(msg_id, body):
    """A frame's payload values (the UART link's messages and the host link's)."""
    return struct.unpack_from(FORMATS[msg_id], body, frame.HEADER)


def name(msg_id):
    return NAMES[msg_id][0]


def fields(msg_id):
    return NAMES[msg_id][1].split()


def schema_text(msg_id):
    return "%s %s %s" % (NAMES[msg_id][0], FORMATS[msg_id][1:], NAMES[msg_id][1])


def fold(text):
    """The schema byte of a layout text: its CRC folded to 8 bits (MAVLink's CRC_EXTRA fold). The board carries
    only the results (common.messages.SCHEMAS)."""
    c = frame.crc16(text.encode())
    return (c & 0xFF) ^ (c >> 8)


def schema_byte(msg_id):
    return fold(schema_text(msg_id))
