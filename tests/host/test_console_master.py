# ddr console and ddr monitor against the master's host link: the whole simulated robot (sim.robot_sim on an
# in-memory listener) bridged to a localhost TCP port, so the console opens it by its socket:// URL as it would the
# robot. Simulated time moves only when the console waits (its sleep, with the controlling links' heartbeats every
# 0.1 s of it) and after each acknowledged frame until it is answered; no test waits on the wall clock for the
# robot's own timers.
import io
import os
import re
import select
import socket
import subprocess
import sys
import threading

import pytest

from common import frame
from common import host_messages as H
from common import messages as M
from ddr import console, console_master, monitor, netrun
from ddr.link import LinkError, Message, RobotLink


class _Conn:
    """One TCP client and its in-memory connection to the board; counts the answers the host still waits for."""

    def __init__(self, sock, mem):
        self.sock = sock
        self.mem = mem
        self.asked = 0
        self.answered = 0
        self.frames_out = 0
        self.host = frame.Parser(self._asked, M.SCHEMAS, M.SIZES, auth=True)
        self.reply = frame.Parser(self._answer, M.SCHEMAS, M.SIZES)

    def _asked(self, msg_id, seq, flags, body, n):
        if flags & frame.FLAG_ACK_REQ:
            self.asked += 1

    def _answer(self, msg_id, seq, flags, body, n):
        self.frames_out += 1
        if msg_id in (M.ACK, M.GAINS, M.CONFIG):
            self.answered += 1


class _Link(RobotLink):
    HEARTBEAT_S = 3600.0  # the bridge's sleep sends the heartbeats, in simulated time


class SteppedRobot:
    SLICE_S = 0.02  # simulated seconds per step
    ANSWER_S = 1.0  # at most this long for the robot to answer a frame (or to say HELLO)
    HEARTBEAT_S = 0.1

    def __init__(self, realtime=False):
        self.robot, self.listener = netrun.robot()  # booted to IDLE, key netrun.KEY
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = "socket://127.0.0.1:%d" % self.server.getsockname()[1]
        self.realtime = realtime  # also keep up with the wall clock (for a console in another process)
        self.conns = []
        self.links = []
        self.accepted = threading.Event()
        self.error = None
        self._wake_r, self._wake_w = os.pipe()
        self._lock = threading.Lock()
        self._requests = []
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # the console's side ------------------------------------------------------------------------------------------

    def open_link(self, key=netrun.KEY):
        def factory(url):
            link = _Link(url, key=key, ack_timeout_s=5.0, retries=1)
            self.links.append(link)
            return link
        return factory

    def session(self, key=netrun.KEY, start=True):
        s = console.Session([console_master.TABLE], self.open_link(key), self.url, out=io.StringIO(),
                            sleep=self.sleep, keepalive_hz=0)
        s.connect()
        if start:
            console_master.TABLE.on_start(s)
        return s

    def sleep(self, seconds):
        left = seconds
        while left > 1e-9:
            for link in self.links:
                if link.controlling and link.error is None and link.ser.is_open:
                    try:
                        link.send(M.HEARTBEAT, (0, 0, 0, 0))
                    except LinkError:
                        pass
            dt = min(self.HEARTBEAT_S, left)
            self.advance(dt)
            left -= dt

    def advance(self, seconds):
        done = threading.Event()
        with self._lock:
            self._requests.append((seconds, done))
        os.write(self._wake_w, b"x")
        assert done.wait(60.0), "the simulated robot did not advance"
        assert self.error is None, self.error

    def close(self):
        for link in self.links:
            link.close()
        self._running = False
        os.write(self._wake_w, b"q")
        self._thread.join(5.0)
        for c in self.conns:
            c.sock.close()
        self.server.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    # the bridge's thread -----------------------------------------------------------------------------------------

    def _slice(self, dt=None):
        self.robot.run(dt or self.SLICE_S)
        for c in list(self.conns):
            out = c.mem.recv()
            if out:
                c.reply.feed(out)
                try:
                    c.sock.sendall(out)
                except OSError:
                    pass

    def _read(self, ready):
        for c in list(self.conns):
            if c.sock not in ready:
                continue
            try:
                data = c.sock.recv(4096)
            except OSError:
                data = b""
            try:
                if not data:
                    raise ConnectionResetError
                c.mem.send(data)
            except ConnectionResetError:  # the host closed, or the board did (a third connection)
                c.mem.close()
                c.sock.close()
                self.conns.remove(c)
                continue
            c.host.feed(data)
        end = self.robot.t_us + self.ANSWER_S * 1e6
        while any(c.asked > c.answered for c in self.conns) and self.robot.t_us < end:
            self._slice()
        for c in self.conns:
            c.answered = c.asked

    def _pending(self):
        socks = [c.sock for c in self.conns]
        return select.select(socks, [], [], 0)[0] if socks else []

    def _run(self):
        import time

        wall0, sim0 = time.monotonic(), self.robot.t_us
        try:
            while self._running:
                socks = [self.server, self._wake_r] + [c.sock for c in self.conns]
                ready = select.select(socks, [], [], 0.005 if self.realtime else None)[0]
                if self.server in ready:
                    sock, _ = self.server.accept()
                    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    # pyserial's socket:// open() discards what arrives before it returns: give it that long
                    # (the one wall-clock wait here; a board's accept takes 40 ms or more anyway)
                    threading.Event().wait(0.05)
                    c = _Conn(sock, self.listener.connect())
                    self.conns.append(c)
                    end = self.robot.t_us + self.ANSWER_S * 1e6
                    while not c.frames_out and self.robot.t_us < end:  # accepted, HELLO sent
                        self._slice()
                    self.accepted.set()
                self._read(ready)
                if self._wake_r in ready:
                    os.read(self._wake_r, 64)
                    with self._lock:
                        todo, self._requests = self._requests, []
                    for seconds, done in todo:
                        end = self.robot.t_us + seconds * 1e6
                        while self.robot.t_us < end - 1:
                            self._read(self._pending())  # (the heartbeats just sent go in first)
                            self._slice(min(self.SLICE_S, (end - self.robot.t_us) * 1e-6))
                        done.set()
                if self.realtime:
                    target = sim0 + (time.monotonic() - wall0) * 1e6
                    while self.robot.t_us < target:
                        self._slice()
        except Exception as exc:  # reported to whoever waits on advance()
            self.error = "%s: %s" % (type(exc).__name__, exc)
            with self._lock:
                for _, done in self._requests:
                    done.set()


@pytest.fixture
def bridge():
    b = SteppedRobot()
    yield b
    b.close()


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "robot.key"
    path.write_text(netrun.KEY.hex() + "\n")
    return str(path)


def replies(out, command):
    """The lines a scripted command printed (the echo '> command' up to the next echo)."""
    block = out.split("> " + command + "\n", 1)[1]
    return block.split("\n> ", 1)[0].rstrip("\n").split("\n")


def script(s, text):
    return s.run_script(io.StringIO(text)), s.out.getvalue()


def test_status_names_the_mode_and_arm_disarm(bridge):
    s = bridge.session()
    rc, out = script(s, "status\narm\nstatus\ndisarm\n")
    assert rc == 0, out
    status = replies(out, "status")
    assert status[0].startswith("mode IDLE fault none | no goal | nobody controls | master clock ")
    assert re.fullmatch(r"pose x -?0\.00\d m y -?0\.00\d m heading -?\d\.\d deg", status[1]), status[1]
    assert status[2].startswith("left  setpoint    0.00 rad/s  speed    0.00 rad/s  duty")
    assert status[4] == "slave link: lost 0 rejected 0 reboots 0"
    assert status[5].startswith("host link: accepted ") and "bad_mac 0 stale 0 no_auth 0" in status[5]
    assert replies(out, "arm") == ["mode ARMED"]
    armed = out.split("> status\n")[2].split("\n")
    assert armed[0].startswith("mode ARMED fault none | no goal | we control | master clock ")
    assert replies(out, "disarm") == ["mode IDLE"]


def test_a_path_runs_to_its_end_with_wait(bridge, tmp_path):
    path = tmp_path / "l.csv"
    path.write_text("x_m,y_m\n0,0\n0.3,0\n0.3,0.2\n")
    s = bridge.session()
    rc, out = script(s, "arm\npath %s\nwait\nstatus\n" % path)
    assert rc == 0, out
    assert replies(out, "path %s" % path) == ["PATH 3 points (path) checked and started: OK (wait follows it to its "
                                              "end)"]
    done = replies(out, "wait")
    assert len(done) == 1 and done[0].startswith("goal reached: ARMED at x "), done
    x, y = (float(v) for v in done[0].split()[5:9:3])
    assert abs(x - 0.3) < 0.015 and abs(y - 0.2) < 0.015, done
    assert replies(out, "status")[0].startswith("mode ARMED fault none | no goal | we control")


def test_keyless_console_is_read_only_and_stops_a_robot_another_drives(bridge):
    driver = bridge.session()
    rc, out = script(driver, "arm\ncircle 0.5 3\nwait 1\n")
    assert rc == 0, out
    assert replies(out, "circle 0.5 3") == ["CURVE circle radius 0.5 m, 3 laps: OK (wait follows it to its end)"]
    watcher = bridge.session(key=None)
    rc, out = script(watcher, "status\narm\ngoto 1 1\nstop\nwait 0.5\nstatus\n")
    assert rc == 1
    assert out.startswith("read-only link: no link key (--key-file, $DDR_KEY_FILE or ~/.config/ddr/robot.key); "
                          "status, watch, stop and estop work\n")
    assert out.count("read-only link:") == 1  # said once, at the start
    first, second = out.split("> status\n")[1:3]
    assert first.startswith("mode RUNNING fault none | goal leg ") and "another client controls" in first
    assert replies(out, "arm") == ["error: arm needs the link key: this console's link is read-only (pass "
                                   "--key-file, or set DDR_KEY_FILE; ddr provision writes it)"]
    assert replies(out, "goto 1 1")[0].startswith("error: goto needs the link key")
    assert replies(out, "stop") == ["STOP: goal dropped, holding zero speed"]
    assert second.startswith("mode ARMED fault none | no goal | another client controls")
    rc, out = script(driver, "wait\n")  # the driver's circle ended where the STOP found it, a lap short
    assert rc == 1
    assert replies(out, "wait")[0].startswith("error: the goal was stopped before its end: ARMED at x ")


def test_goals_refused_while_idle_say_the_mode_and_bad_arguments_are_one_line(bridge):
    s = bridge.session()
    bad = ["goto 1", "goto a b", "circle 0", "zigzag 0.3 2 90 --fast", "path /nonexistent.csv", "path x.csv spiral",
           "stream 99", "gains set x 1 1 1", "config set colour=red", "wait -1"]
    rc, out = script(s, "goto 1 0\n" + "\n".join(bad) + "\n")
    assert rc == 1
    assert replies(out, "goto 1 0") == ["error: GOTO refused: BAD_STATE (the robot is IDLE)"]
    for line in bad:
        reply = replies(out, line)
        assert len(reply) == 1 and reply[0].startswith("error: "), (line, reply)


def test_gains_and_config_relayed_to_the_slave(bridge):
    s = bridge.session()
    rc, out = script(s, "gains set both 51.9001 865.0003 29.9999\ngains r\nconfig\nconfig set ma_window=1\n")
    assert rc == 0, out
    assert replies(out, "gains set both 51.9001 865.0003 29.9999") == [
        "SET_GAINS both: OK",
        "gains l: kp 51.9001 ki 865.0003 awc_gain 29.9999 (e4 519001 8650003 299999) read back bit-exact",
        "gains r: kp 51.9001 ki 865.0003 awc_gain 29.9999 (e4 519001 8650003 299999) read back bit-exact"]
    assert replies(out, "gains r") == ["gains r: kp 51.9001 ki 865.0003 awc_gain 29.9999 (e4 519001 8650003 299999)"]
    assert replies(out, "config")[0].startswith("config: decode ")
    assert replies(out, "config set ma_window=1") == [
        "SET_CONFIG: OK (the master checks the slave again: BOOT, then IDLE)", "mode IDLE",
        "config: decode 1 estimator ma ma_window 1 loop_hz 100 awc static pll_bw 45.0 rad/s duty_limit 1023 "
        "deadzone 0"]


def test_help_watch_and_disarm_on_exit(bridge):
    out = io.StringIO()
    rc = console.run([console_master.TABLE], bridge.url, stdin=io.StringIO("help wait\narm\nwatch 0.2\n"), out=out,
                     keepalive_hz=0, open_link=bridge.open_link(), sleep=bridge.sleep)
    text = out.getvalue()
    assert rc == 0, text
    assert replies(text, "help wait")[:2] == ["wait [SECONDS]", "  wait for the goal to end (or pause SECONDS)"]
    lines = replies(text, "watch 0.2")
    assert len(lines) == 3 and lines[-1] == "mode IDLE"  # the last: disarmed on exit
    for line in lines[:2]:
        assert re.match(r"t \d+\.\d\d s ARMED \| no goal \| x \S+ m y \S+ m heading \S+ deg \| sp 0.00 0.00 w ", line)
    assert "console commands:" not in text
    s = bridge.session()
    assert "wait" not in [c.name for c in s.tables[0].commands]  # the master's wait stands for the builtin


def test_the_ddr_console_command_finds_the_master(key_file):
    robot = SteppedRobot(realtime=True)  # another process: the robot keeps up with the wall clock as well
    try:
        proc = subprocess.run([sys.executable, "-m", "ddr.cli", "console", "--port", robot.url, "--key-file", key_file],
                              input="status\narm\nbogus\n", capture_output=True, text=True, timeout=60)
        assert proc.returncode == 1, proc.stderr
        out = proc.stdout
        assert replies(out, "status")[0].startswith("mode IDLE fault none | no goal | ")
        assert replies(out, "arm") == ["mode ARMED"]
        assert replies(out, "bogus")[0] == "error: unknown command 'bogus' (help lists them)"
        assert out.rstrip().endswith("mode IDLE")  # disarmed on leaving
        assert "read-only" not in out and proc.stderr == ""
    finally:
        robot.close()


def test_monitor_names_the_masters_modes(bridge):
    out, err = io.StringIO(), io.StringIO()
    t = threading.Thread(target=monitor.run, args=(bridge.url,), kwargs={"count": 3, "duration": 30, "out": out,
                                                                          "err": err})
    t.start()
    assert bridge.accepted.wait(10)
    bridge.advance(1.2)  # the master's HEARTBEAT goes to every client twice a second
    t.join(30)
    lines = out.getvalue().splitlines()
    assert len(lines) == 3, lines
    assert " from-master HELLO      seq=" in lines[0] and " has_key=yes controlled=no max_rate_hz=20" in lines[0]
    for line in lines[1:]:
        assert " HEARTBEAT " in line and " mode=IDLE fault=none " in line, line
    pose = Message(H.POSE, 7, 0, (1500, 400, -300, 1571, 1200, 1100, 1190, 1090, 500, 480, 3, 0, 2, 3), 0.0)
    assert monitor.master_line(1.0, pose).endswith(" mode=RUNNING fault=none leg=2 legs=3")
    stats = Message(H.HOST_STATS, 8, 0, (0, 0, 0, 12, 1, 0, 2, 0, 2, 2), 0.0)
    assert monitor.master_line(1.0, stats).endswith(" no_auth=2 tx_dropped=0 clients=2 controlled=another")
