# ddr monitor: every frame off a port as one named line, rejected frames counted, and a clean exit on --count,
# Ctrl-C, a closed pipe (`| head`) and a lost link. Against the stepped simulated slave on a pty, a pyserial
# loop:// port and a localhost TCP server.
import io
import os
import re
import select
import signal
import socket
import subprocess
import sys
import threading

import pytest
import serial

from common import messages as M
from ddr import monitor
from ddr.errors import DdrError
from ddr.link import Peer
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim

TLM = (1234, 2000, -2000, 1990, -1985, 77, -77, 400, -401, M.ARMED, M.FLAG_SATURATED | M.FLAG_STALE_COMMAND)


@pytest.fixture
def slave(tmp_path):
    ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")))
    path = ep.start()
    yield ep, path
    try:
        ep.close()
    except OSError:  # a test closed it already
        pass


def test_the_simulated_slave_frame_by_frame(slave):
    ep, path = slave
    ser = serial.serial_for_url(path, timeout=0.1)  # open before the slave talks: opening flushes the input
    ser.write(Peer().frame(M.SET_MODE, (M.ARMED, 0), ack=True))  # answered with an ACK
    ep.advance(0.3)
    out, err = io.StringIO(), io.StringIO()
    assert monitor.run(path, count=16, out=out, err=err, ser=ser) == 0
    lines = out.getvalue().splitlines()
    assert len(lines) == 16
    ack = [ln for ln in lines if " ACK " in ln]
    assert len(ack) == 1 and ack[0].split()[1:] == ["from-slave", "ACK", "seq=%s" % ack[0].split("seq=")[1].split()[0],
                                                    "acked_id=SET_MODE", "acked_seq=0", "result=OK"]
    tlm = [ln for ln in lines if " TELEMETRY " in ln]
    assert len(tlm) >= 10
    assert tlm[-1].endswith("mode=ARMED flags=CONFIG_DEFAULTS|STALE_COMMAND")  # armed, no speed command yet
    assert " sp_l_crad_s=0 " in tlm[-1] and " duty_l=0 " in tlm[-1]
    hb = [ln for ln in lines if " HEARTBEAT " in ln]
    assert hb and hb[0].split()[1] == "from-slave" and hb[0].endswith("status=CONFIG_DEFAULTS|STALE_COMMAND last_err=RUNNING_ON_DEFAULTS")
    for ln in lines:
        t, direction, name, seq = ln.split()[:4]
        assert float(t) >= 0 and seq.startswith("seq=")
    assert err.getvalue().startswith("monitor: ")
    assert "(16 shown); rejected: crc_err 0 cobs_err 0 overflow 0 bad_len 0 bad_version 0 unknown_id 0" in err.getvalue()


def test_every_field_named_and_rejected_frames_counted():
    p = Peer()
    good = p.frame(M.TELEMETRY, TLM)
    bad = bytearray(p.frame(M.TELEMETRY, TLM))
    bad[7] ^= 0x10  # one flipped bit: a CRC error
    ser = serial.serial_for_url("loop://", timeout=0.1)
    ser.write(good + bytes(bad) + b"\x00garbage\x01\x00" + p.frame(M.ACK, (M.SET_GAINS, 9, M.BAD_STATE)))
    out, err = io.StringIO(), io.StringIO()
    assert monitor.run("loop://", count=2, out=out, err=err, ser=ser) == 0
    first, second = out.getvalue().splitlines()
    assert first.split(None, 1)[1] == ("from-slave TELEMETRY  seq=0   t_ms=1234 sp_l_crad_s=2000 sp_r_crad_s=-2000 "
                                       "w_l_crad_s=1990 w_r_crad_s=-1985 count_l=77 count_r=-77 duty_l=400 "
                                       "duty_r=-401 mode=ARMED flags=STALE_COMMAND|SATURATED")
    assert second.split(None, 1)[1] == "from-slave ACK        seq=2   acked_id=SET_GAINS acked_seq=9 result=BAD_STATE"
    assert err.getvalue() == ("monitor: 2 frames decoded (2 shown); rejected: crc_err 1 cobs_err 1 overflow 0 "
                              "bad_len 0 bad_version 0 unknown_id 0; sequence gaps 1\n")


def test_a_closed_pipe_ends_it_quietly():
    class Closed(io.StringIO):
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

    ser = serial.serial_for_url("loop://", timeout=0.1)
    ser.write(Peer().frame(M.ESTOP, (0,)))
    err = io.StringIO()
    assert monitor.run("loop://", out=Closed(), err=err, ser=ser) == 0
    assert err.getvalue().startswith("monitor: 1 frames decoded (0 shown)")


def test_a_lost_link_is_one_line_after_the_counters(slave):
    ep, path = slave
    ser = serial.serial_for_url(path, timeout=0.1)
    ep.advance(0.05)
    ep.close()
    out, err = io.StringIO(), io.StringIO()
    with pytest.raises(DdrError, match="^link lost: %s: device disconnected$" % path):
        monitor.run(path, out=out, err=err, ser=ser)
    assert err.getvalue().startswith("monitor: ")


class Talker:
    """A localhost TCP port (socket://) that sends a burst of frames whenever burst() is called."""

    def __init__(self):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = "socket://127.0.0.1:%d" % self.server.getsockname()[1]
        self.peer = Peer()
        self.accepted = threading.Event()
        self.conn = None
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        self.conn, _ = self.server.accept()
        self.accepted.set()

    def burst(self, n=50):
        assert self.accepted.wait(60), "ddr monitor never connected"
        self.conn.sendall(b"".join(self.peer.frame(M.TELEMETRY, TLM) for _ in range(n)))

    def close(self):
        if self.conn is not None:
            self.conn.close()
        self.server.close()


@pytest.fixture
def talker():
    t = Talker()
    yield t
    t.close()


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background job's SIG_IGN would keep Python's handler out


def _monitor(url, *extra):
    # block-buffered stdout, as a pipe normally is: lines reach the test at the monitor's flush, after it has
    # counted them (PYTHONUNBUFFERED would let a line out before the count that the summary reads)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    return subprocess.Popen([sys.executable, "-m", "ddr.cli", "monitor", "--port", url, *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)


def _first_line(proc, talker, tries=60, burst=50):
    """The monitor's first stdout line, within `tries` seconds: a bounded wait on the pipe (while nothing has been
    read, Python's buffer is empty and the pipe's readiness tells), with `burst` frames sent before each wait."""
    for _ in range(tries):
        if burst:
            talker.burst(burst)
        if select.select([proc.stdout], [], [], 1.0)[0]:
            return proc.stdout.readline()
    raise AssertionError("ddr monitor printed nothing in %d s" % tries)


def test_head_closing_the_pipe_is_a_clean_exit(talker):
    proc = _monitor(talker.url)
    assert " TELEMETRY " in _first_line(proc, talker)  # as `| head -1` reads
    proc.stdout.close()
    try:
        talker.burst()  # the next lines meet the closed pipe (unless the rest of the first burst did already)
    except (BrokenPipeError, ConnectionResetError):  # ... and the monitor has gone
        pass
    assert proc.wait(timeout=60) == 0
    err = proc.stderr.read()
    assert "Traceback" not in err and err.startswith("monitor: ")


def test_ctrl_c_is_a_clean_exit_with_the_counters(talker):
    # (pyserial's socket:// open() discards what arrived before it returned, so a burst may be lost: bursts of 3
    # are sent until the monitor shows one, and the counters are read as multiples of 3)
    proc = _monitor(talker.url)
    assert " TELEMETRY " in _first_line(proc, talker, burst=3)
    for _ in range(2):  # the rest of that burst (the monitor flushes each line)
        assert " TELEMETRY " in proc.stdout.readline()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 0
    err = proc.stderr.read()
    m = re.fullmatch(r"monitor: (\d+) frames decoded \((\d+) shown\); rejected: crc_err 0 cobs_err 0 overflow 0 "
                     r"bad_len 0 bad_version 0 unknown_id 0; sequence gaps (\d+)\n", err)
    assert m and m.group(1) == m.group(2) and int(m.group(1)) % 3 == 0 and int(m.group(3)) % 3 == 0, err


def test_count_stops_it_and_a_closed_socket_is_one_line(talker):
    proc = _monitor(talker.url, "--count", "5")
    for _ in range(60):  # bursts until it has its 5 (a first one may meet the port still opening)
        talker.burst(8)
        try:
            out, err = proc.communicate(timeout=1.0)
            break
        except subprocess.TimeoutExpired:
            continue
    else:
        raise AssertionError("ddr monitor --count 5 never finished")
    assert proc.returncode == 0 and len(out.splitlines()) == 5
    proc = _monitor(talker.url)  # the talker accepts once: this one finds the port closed
    talker.close()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == ""
    assert err.splitlines()[-1].startswith("ddr: error: ")
    assert "Traceback" not in err
