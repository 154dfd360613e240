# ddr monitor: every frame decoded off a serial port (any pyserial URL), one line each, and the rejected-frame
# counters on exit. Passive: it sends nothing, so it can sit on a line with a generic serial tool's adapter. On the
# master's host link (its first frame is HELLO) modes and faults are the master's; on one direction of the UART
# (--from master|slave, else guessed from the messages) the sender's, and sequence gaps are counted per sender.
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


def uart_master_line(t_s, msg):
    """A monitor line for a frame the master sent the slave on their UART: its HEARTBEAT's mode and fault named
    as the master's."""
    return _uart_line(t_s, msg, "to-slave", _MASTER)


def slave_line(t_s, msg):
    """A monitor line for a frame the slave sent (its HEARTBEAT too: direction from-slave)."""
    return _uart_line(t_s, msg, "from-slave", {})


def _uart_line(t_s, msg, direction, names):
    ack = " ack_req" if msg.flags & frame.FLAG_ACK_REQ else ""
    fields = []
    for n, v in zip(protocol.fields(msg.msg_id), msg.values):
        f = names.get((msg.msg_id, n))
        fields.append("%s=%s" % (_MASTER_FIELD.get((msg.msg_id, n), n) if names else n,
                                 f(v) if f else wire_text.field_text(msg.msg_id, n, v)))
    return "%9.3f %-10s %-10s seq=%-3d %s%s" % (t_s, direction, msg.name, msg.seq, " ".join(fields), ack)


SENDERS = ("master", "slave")


class Senders:
    """Who sent each frame (the --from given, else the message's own direction, else the sender this line's
    first frame of known direction named) and the sequence gaps per sender: each node numbers its own frames."""

    def __init__(self, sender=None):
        self.fixed = sender
        self.guess = None
        self.gaps = {}
        self._last = {}

    def feed(self, msg, host_link=False):
        who = "master" if host_link else self.fixed
        if who is None:
            known = "master" if msg.msg_id in wire_text.TO_SLAVE else \
                "slave" if msg.msg_id in wire_text.FROM_SLAVE else None
            if self.guess is None and known is not None:
                self.guess = known  # the frames before it, of unknown sender, were its (one sender a line)
                if "?" in self._last:
                    self._last.setdefault(known, self._last.pop("?"))
                    self.gaps[known] = self.gaps.get(known, 0) + self.gaps.pop("?", 0)
            who = known or self.guess
        key = who or "?"
        last = self._last.get(key)
        if last is not None and msg.seq != last:
            self.gaps[key] = self.gaps.get(key, 0) + ((msg.seq - last - 1) & 0xFF)
        self.gaps.setdefault(key, 0)
        self._last[key] = msg.seq
        return who

    def text(self):
        total = "sequence gaps %d" % sum(self.gaps.values())
        if len(self.gaps) < 2:
            return total
        return total + " (%s)" % ", ".join("from %s %d" % ("unknown" if k == "?" else k, v)
                                           for k, v in sorted(self.gaps.items()))


def summary(peer, shown, senders=None):
    st = peer.stats()
    rejected = " ".join("%s %d" % (k, v) for k, v in st.items() if k not in ("received", "seq_gap"))
    gaps = senders.text() if senders is not None else "sequence gaps %d" % st["seq_gap"]
    return "monitor: %d frames decoded (%d shown); rejected: %s; %s" % (st["received"], shown, rejected, gaps)


def _quiet_stdout():
    """After a broken pipe (`ddr monitor | head`): stdout goes to /dev/null, so the interpreter's final flush does
    not fail again (the Python documentation's recipe for SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def run(url, count=None, duration=None, baudrate=115200, out=None, err=None, ser=None, sender=None):
    """Print frames until count frames, duration seconds, Ctrl-C, a closed pipe or a lost link; returns 0, or
    raises DdrError (cannot open, link lost) after the counters are printed. sender: "master" or "slave", who
    sends every frame on this line (one direction of a UART tap); None: guessed frame by frame."""
    import serial

    if sender not in (None,) + SENDERS:
        raise DdrError("--from %s: master or slave" % sender)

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
    senders = Senders(sender)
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
                who = senders.feed(msg, master)
                line = master_line if master else uart_master_line if who == "master" else \
                    slave_line if who == "slave" else wire_text.frame_line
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
        err.write(summary(peer, shown, senders) + "\n")
        err.flush()
    if lost:
        raise DdrError("link lost: %s: %s" % (url, lost))
    return 0
