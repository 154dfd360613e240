# ddr monitor: every frame decoded off a serial port (any pyserial URL), one line each, and the rejected-frame
# counters on exit. Passive: it sends nothing, so it can sit on a line with a generic serial tool's adapter.
import os
import sys
import time

from ddr import ports, wire_text
from ddr.errors import DdrError
from ddr.link import Peer

READ_CHUNK = 4096
READ_TIMEOUT_S = 0.1  # how often --duration is checked when the line is quiet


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
                out.write(wire_text.frame_line(msg.t_rx - t0, msg) + "\n")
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
