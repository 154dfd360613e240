# ddr monitor: every frame decoded off a serial port (any pyserial URL), one line each, and the rejected-frame
# counters on exit. Passive: it sends nothing, so it can sit on a line with a generic serial tool's adapter. On the
# master's host link (its first frame is HELLO) modes and faults are the master's.
import os
import sys
import time

from common import frame
from common import host_messages as H
from common import messages as M
from ddr import ports, protocol, wire_text
from ddr.errors import DdrError
from ddr.link import Peer

READ_CHUNK = 4096
READ_TIMEOUT_S = 0.1  # how often --duration is checked when the line is quiet


def _named(names, v):
    return names[v] if 0 <= v < len(names) else "%d?" % v


_YES_NO = ("no", "yes")
# the master's numbers where they differ from the slave's (its HEARTBEAT carries the fault where the slave's has
# status flags)
_MASTER = {
    (M.HEARTBEAT, "mode"): lambda v: _named(protocol.MASTER_MODES, v),
    (M.HEARTBEAT, "status"): lambda v: _named(protocol.MASTER_FAULTS, v),
    (H.POSE, "mode"): lambda v: _named(protocol.MASTER_MODES, v),
    (H.POSE, "fault"): lambda v: _named(protocol.MASTER_FAULTS, v),
    (H.HELLO, "has_key"): lambda v: _named(_YES_NO, v),
    (H.HELLO, "controlled"): lambda v: _named(_YES_NO, v),
    (H.HOST_STATS, "controlled"): lambda v: _named(("nobody", "you", "another"), v),
}
_MASTER_FIELD = {(M.HEARTBEAT, "status"): "fault"}


def master_line(t_s, msg):
    """A monitor line for a frame from the master's host link: its modes and faults by name."""
    ack = " ack_req" if msg.flags & frame.FLAG_ACK_REQ else ""
    fields = []
    for n, v in zip(protocol.fields(msg.msg_id), msg.values):
        f = _MASTER.get((msg.msg_id, n))
        fields.append("%s=%s" % (_MASTER_FIELD.get((msg.msg_id, n), n),
                                 f(v) if f else wire_text.field_text(msg.msg_id, n, v)))
    return "%9.3f %-11s %-10s seq=%-3d %s%s" % (t_s, "from-master", msg.name, msg.seq, " ".join(fields), ack)


def summary(peer, shown):
    st = peer.stats()
    rejected = " ".join("%s %d" % (k, v) for k, v in st.items() if k not in ("received", "seq_gap"))
    return "monitor: %d frames decoded (%d shown); rejected: %s; sequence gaps %d" % (
        st["received"], shown, rejected, st["seq_gap"])


def _quiet_stdout():
    """After a broken pipe (`ddr monitor | head`): stdout goes to /dev/null, so the interpreter's final flush does
    not fail again (the Python documentation's recipe for SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def run(url, count=None, duration=None, baudrate=115200, out=None, err=None, ser=None):
    """Print frames until count frames, duration seconds, Ctrl-C, a closed pipe or a lost link; returns 0, or
    raises DdrError (cannot open, link lost) after the counters are printed."""
    import serial

    out = out or sys.stdout
    err = err or sys.stderr
    if ser is None:
        try:
            ser = serial.serial_for_url(url, baudrate=baudrate, timeout=READ_TIMEOUT_S)
        except (serial.SerialException, ValueError) as exc:
            raise DdrError("cannot open %s: %s" % (url, exc)) from None
    peer = Peer()
    t0 = time.monotonic()
    shown = 0
    lost = None
    master = False  # the master's host link: it says HELLO first
    try:
        while count is None or shown < count:
            if duration is not None and time.monotonic() - t0 >= duration:
                break
            try:
                data = ser.read(1)  # returns as soon as a byte is there: each line's time is when it came
                if data:
                    data += ser.read(min(ser.in_waiting, READ_CHUNK))
            except (serial.SerialException, OSError) as exc:
                lost = ports.plain_reason(str(exc))
                break
            if not data:
                continue
            peer.feed(data)  # the parser calls back per frame; lines are written here, outside the parser
            while peer.inbox and (count is None or shown < count):
                msg = peer.inbox.popleft()
                master = master or msg.msg_id == H.HELLO
                line = master_line if master else wire_text.frame_line
                out.write(line(msg.t_rx - t0, msg) + "\n")
                shown += 1
            peer.inbox.clear()
            out.flush()
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:
        if out is sys.stdout:
            _quiet_stdout()
    finally:
        ser.close()
        err.write(summary(peer, shown) + "\n")
        err.flush()
    if lost:
        raise DdrError("link lost: %s: %s" % (url, lost))
    return 0
