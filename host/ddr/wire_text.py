# Messages as people read them: modes, flag bits, ACK results, ERROR codes and enumerated fields by name, and one
# line per frame (ddr monitor, ddr console). ddr.protocol owns the message and field names; this owns the wording.
from common import frame
from common import host_messages as H
from common import messages as M
from ddr import protocol

# flag bits (HEARTBEAT.status, TELEMETRY.flags), named from common.messages' FLAG_* constants
FLAG_NAMES = tuple(sorted(((getattr(M, k), k[5:]) for k in dir(M) if k.startswith("FLAG_"))))
# ERROR.code and HEARTBEAT.last_err (firmware/slave/node.py's _ERR_* numbers: the board carries only those)
ERROR_NAMES = {0: "none", 1: "SETTINGS_NOT_SAVED", 2: "RUNNING_ON_DEFAULTS", 3: "LINK_LOST", 4: "MISSED_EDGES",
               5: "CRASH", 6: "PI_NONFINITE"}
SIDES = ("l", "r", "both")
ESTIMATORS = ("ma", "pll")
AWC_MODES = ("none", "clamp", "static")

# which way a message goes on a link to the slave (HEARTBEAT: every node sends it)
TO_SLAVE = frozenset((M.SET_SPEED, M.SET_GAINS, M.GET_GAINS, M.SET_CONFIG, M.GET_CONFIG, M.SET_DUTY, M.SET_MODE,
                      M.ESTOP))
FROM_SLAVE = frozenset((M.GAINS, M.CONFIG, M.TELEMETRY, M.ACK, M.ERROR, M.LINK_STATS))


def _named(table, v):
    return table[v] if 0 <= v < len(table) else "%d?" % v


def mode_name(v):
    return _named(protocol.SLAVE_MODES, v)


def result_name(v):
    return _named(protocol.RESULTS, v)


def error_name(v):
    return ERROR_NAMES.get(v, "%d?" % v)


def flag_names(bits):
    """'SATURATED|STALE_COMMAND', or 'none'; unknown bits as hex."""
    names = [n for b, n in FLAG_NAMES if bits & b]
    rest = bits & ~sum(b for b, _ in FLAG_NAMES)
    if rest:
        names.append("0x%02x" % rest)
    return "|".join(names) or "none"


def message_name(msg_id):
    return protocol.NAMES[msg_id][0] if msg_id in protocol.NAMES else "0x%02x" % msg_id


def direction(msg_id):
    return "to-slave" if msg_id in TO_SLAVE else ("from-slave" if msg_id in FROM_SLAVE else "-")


# (message id or None for any, field name) -> how its integer reads
_ENUMS = {
    (None, "mode"): mode_name,
    (M.HEARTBEAT, "status"): flag_names,
    (M.TELEMETRY, "flags"): flag_names,
    (M.HEARTBEAT, "last_err"): error_name,
    (M.ERROR, "code"): error_name,
    (M.ACK, "result"): result_name,
    (M.ACK, "acked_id"): message_name,
    (None, "side"): lambda v: _named(SIDES, v),
    (None, "estimator"): lambda v: _named(ESTIMATORS, v),
    (None, "awc"): lambda v: _named(AWC_MODES, v),
    (M.LINK_STATS, "uart_overrun"): lambda v: "n/a" if v == 0xFFFF else str(v),
    (H.POSE, "mode"): lambda v: _named(protocol.MASTER_MODES, v),  # POSE is the master's: its modes, its faults
    (H.POSE, "fault"): lambda v: _named(protocol.MASTER_FAULTS, v),
}


def field_text(msg_id, name, v):
    f = _ENUMS.get((msg_id, name)) or _ENUMS.get((None, name))
    return f(v) if f else str(v)


def fields_text(msg_id, values):
    """'name=value ...' in wire order, enumerations named, numbers as sent (units in the field names)."""
    return " ".join("%s=%s" % (n, field_text(msg_id, n, v)) for n, v in zip(protocol.fields(msg_id), values))


def frame_line(t_s, msg):
    """One received message as a monitor line: time, direction, name, seq, fields, ACK_REQ when set."""
    ack = " ack_req" if msg.flags & frame.FLAG_ACK_REQ else ""
    return "%9.3f %-10s %-10s seq=%-3d %s%s" % (t_s, direction(msg.msg_id), msg.name, msg.seq,
                                               fields_text(msg.msg_id, msg.values), ack)
