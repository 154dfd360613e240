# ddr console against the simulated slave over a real pty and over localhost TCP (socket://, ddr sim serve --tcp's
# endpoint), scripted as a user would type it: names in the output, gains bit-exact, one line per failure, unplug
# and reconnect. The simulator is stepped: the console's waits advance it, so no test depends on the wall clock.
import io
import re
import subprocess
import sys

import pytest

from ddr import console, console_slave, ports
from ddr.cli import main
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim

SLOW_ACK = console.open_serial(ack_timeout_s=5.0, retries=1)  # stepped replies come at once; a busy CI is slow


class Robot:
    """A stepped simulated slave on a pty, and console sessions against it."""

    def __init__(self, tmp_path, tcp_port=None):
        self.ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")), tcp_port=tcp_port)
        self.path = self.ep.start()
        self.sessions = []

    def session(self, url=None):
        out = io.StringIO()
        s = console.Session([console_slave.TABLE], SLOW_ACK, url or self.path, out=out, sleep=self.ep.advance,
                            keepalive_hz=0)
        s.connect()
        self.sessions.append(s)
        return s

    def script(self, text, url=None):
        s = self.session(url)
        rc = s.run_script(io.StringIO(text))
        return rc, s.out.getvalue()

    def close(self):
        for s in self.sessions:
            s.close()
        try:
            self.ep.close()
        except OSError:  # a test closed it already (the endpoint's close is not idempotent)
            pass


@pytest.fixture
def robot(tmp_path):
    r = Robot(tmp_path)
    yield r
    r.close()


def replies(out, command):
    """The lines a scripted command printed (the echo '> command' up to the next echo)."""
    block = out.split("> " + command + "\n", 1)[1]
    return block.split("\n> ", 1)[0].rstrip("\n").split("\n")


def test_modes_and_refusals_are_named(robot):
    rc, out = robot.script("status\narm\nstatus\ngains set l 1 1 1\ndisarm\n")
    assert rc == 1  # the refused SET_GAINS
    assert replies(out, "status")[0].startswith("mode DISARMED flags CONFIG_DEFAULTS")
    assert replies(out, "arm") == ["mode ARMED"]
    assert replies(out, "gains set l 1 1 1") == ["error: SET_GAINS refused: BAD_STATE (the slave is ARMED)"]
    assert replies(out, "disarm") == ["mode DISARMED"]


def test_gains_round_trip_bit_exact(robot, tmp_path):
    rc, out = robot.script("gains set both 51.9001 865.0003 29.9999\ngains\n")  # odd values: a float would show
    assert rc == 0
    assert replies(out, "gains set both 51.9001 865.0003 29.9999") == [
        "SET_GAINS both: OK",
        "gains l: kp 51.9001 ki 865.0003 awc_gain 29.9999 (e4 519001 8650003 299999) read back bit-exact",
        "gains r: kp 51.9001 ki 865.0003 awc_gain 29.9999 (e4 519001 8650003 299999) read back bit-exact"]
    assert replies(out, "gains")[1] == "gains r: kp 51.9001 ki 865.0003 awc_gain 29.9999 (e4 519001 8650003 299999)"
    assert robot.ep.sim.node.gains_e4 == {"l": [519001, 8650003, 299999], "r": [519001, 8650003, 299999]}


def test_unsafe_gains_and_too_many_decimals_are_refused(robot):
    rc, out = robot.script("gains set r 500 1 1\ngains set l 45.00001 1 1\n")
    assert rc == 1
    assert replies(out, "gains set r 500 1 1") == ["error: gains set r: gains_r.kp must be at most 55 duty per rad/s "
                                                   "(the slave refuses it: nothing was sent; docs/anti-windup.md)"]
    assert replies(out, "gains set l 45.00001 1 1") == [
        "error: kp: a number from 0 to 107374.1823 with at most 4 decimals, got '45.00001'"]


def test_speed_moves_the_wheels_and_status_reads_them(robot):
    rc, out = robot.script("arm\nspeed 20 -20 --for 0.4\nstatus\n")
    assert rc == 0
    assert replies(out, "speed 20 -20 --for 0.4") == ["SET_SPEED left 20 right -20 rad/s, ttl 300 ms: OK",
                                                      "held 0.4 s; the command lapses in 300 ms"]
    mode, left, right = replies(out, "status")
    assert mode.startswith("mode ARMED flags ")
    sp, w = (float(v) for v in re.findall(r"(-?\d+\.\d+) rad/s", left))
    assert sp == 20.0 and 18.0 < w < 21.0
    sp, w = (float(v) for v in re.findall(r"(-?\d+\.\d+) rad/s", right))
    assert sp == -20.0 and -21.0 < w < -18.0


def test_speed_refused_while_disarmed_and_duty_needs_bench(robot):
    rc, out = robot.script("speed 5 5\nduty 100 100\nbench\nduty 300 -300 --for 0.2\nstatus\ndisarm\n")
    assert rc == 1
    assert replies(out, "speed 5 5") == ["error: SET_SPEED refused: BAD_STATE (the slave is DISARMED)"]
    assert replies(out, "duty 100 100") == ["error: SET_DUTY needs BENCH mode (the slave is DISARMED): bench first"]
    assert replies(out, "duty 300 -300 --for 0.2")[0] == "SET_DUTY left 300 right -300, ttl 300 ms: OK"
    status = replies(out, "status")
    assert status[0].startswith("mode BENCH")
    assert "duty   300" in status[1] and "duty  -300" in status[2]


def test_estop_latches_until_clear(robot):
    rc, out = robot.script("arm\nestop\narm\nclear\narm\n")
    assert rc == 1
    assert replies(out, "estop") == ["mode ESTOP (latched: clear releases it)"]
    assert out.count("error: SET_MODE refused: BAD_STATE (the slave is ESTOP)") == 1
    assert replies(out, "clear") == ["mode DISARMED"]
    assert out.rstrip().endswith("> arm\nmode ARMED")


def test_config_by_name(robot):
    rc, out = robot.script("config set estimator=ma ma_window=2 awc=clamp pll_bw=45\nconfig set decode=3\n")
    assert replies(out, "config set estimator=ma ma_window=2 awc=clamp pll_bw=45") == [
        "SET_CONFIG: OK",
        "config: decode 1 estimator ma ma_window 2 loop_hz 100 awc clamp pll_bw 45.0 rad/s duty_limit 1023 deadzone 0"]
    assert replies(out, "config set decode=3") == ["error: decode: 1, 2 or 4, got '3'"]
    assert rc == 1


def test_a_bad_command_is_one_line_and_the_console_goes_on(robot):
    bad = ["bogus 1 2", "speed x", "speed 1 2 --ttl 0", "speed 1 2 --fast", "gains set x 1 1 1",
           "config set colour=red", "watch forever", "wait -1", "estop 300", 'arm "unclosed']
    rc, out = robot.script("\n".join(bad + ["gains l"]) + "\n")
    assert rc == 1
    for line in bad:
        reply = replies(out, line)
        assert len(reply) == 1 and reply[0].startswith("error: "), (line, reply)
    assert replies(out, "gains l") == ["gains l: kp 45.0000 ki 375.0000 awc_gain 8.0000 (e4 450000 3750000 80000)"]


def test_watch_off_a_terminal_prints_plain_lines(robot):
    rc, out = robot.script("arm\nspeed 10 10\nwatch 0.2\n")
    assert rc == 0
    lines = replies(out, "watch 0.2")
    assert len(lines) == 2
    for line in lines:
        assert re.match(r"t \d+\.\d\d s ARMED flags \S+ \| sp \S+ \S+ w \S+ \S+ rad/s \| duty \S+ \S+ \| rx ", line)
    assert "| sp 10.00 10.00 w " in lines[-1]  # within the command's 300 ms


def test_help_lists_every_table_and_says_more_per_command(robot):
    rc, out = robot.script("help\nhelp speed\nhelp nothing\n")
    assert "console commands:" in out and "slave commands:" in out
    assert replies(out, "help speed")[:2] == ["speed LEFT RIGHT [--ttl MS] [--for S]",
                                             "  SET_SPEED, wheel speeds in rad/s (ARMED)"]
    assert replies(out, "help nothing") == ["error: no command 'nothing' (help lists them)"]


def test_completion(robot):
    s = robot.session()
    assert s.completions("ga") == ["gains"]
    assert s.completions("gains ") == ["set", "l", "r", "both"]
    assert s.completions("gains set b") == ["both"]
    assert s.completions("config set est") == ["estimator=ma", "estimator=pll"]
    assert s.completions("help ar") == ["arm"]
    assert "reconnect" in s.completions("")


def test_unplug_is_one_line_then_reconnect(robot, tmp_path):
    s = robot.session()
    assert s.execute("arm")
    robot.ep.close()  # the adapter is pulled out
    assert not s.execute("arm")
    assert not s.execute("status")
    lines = s.out.getvalue().splitlines()
    assert lines[1] == "link lost: %s: device disconnected (reconnect when it is back)" % robot.path
    assert lines[2:] == ["error: not connected: reconnect [URL]"]

    robot.ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")))  # plugged in again
    path = robot.ep.start()
    s.sleep = robot.ep.advance
    assert s.execute("reconnect " + path)
    assert s.execute("status")
    assert s.out.getvalue().splitlines()[3:5] == ["connected to " + path, "mode DISARMED flags CONFIG_DEFAULTS | uptime "
                                                  "0.0 s last_err RUNNING_ON_DEFAULTS"]


def test_run_disarms_on_exit_and_returns_the_exit_code(robot):
    out = io.StringIO()
    rc = console.run([console_slave.TABLE], robot.path, stdin=io.StringIO("arm\n"), out=out, keepalive_hz=0,
                     open_link=SLOW_ACK, sleep=robot.ep.advance)
    assert rc == 0
    assert out.getvalue() == "> arm\nmode ARMED\nmode DISARMED\n"
    out = io.StringIO()
    rc = console.run([console_slave.TABLE], robot.path, stdin=io.StringIO("# a comment\n\nnope\nquit\narm\n"),
                     out=out, keepalive_hz=0, open_link=SLOW_ACK, sleep=robot.ep.advance)
    assert rc == 1
    assert out.getvalue() == "> nope\nerror: unknown command 'nope' (help lists them)\n> quit\n"


def test_over_localhost_tcp(tmp_path):
    """The socket:// URL form, as a robot on Wi-Fi or a serial server offers it: ddr sim serve --tcp's endpoint."""
    robot = Robot(tmp_path, tcp_port=0)
    try:
        url = robot.ep.tcp.url
        s = robot.session(url)
        assert s.execute("arm") and s.execute("disarm")
        assert s.execute("gains set l 40.1234 300 8")
        robot.ep.close()  # the robot's Wi-Fi drops
        assert not s.execute("gains")
        lines = s.out.getvalue().splitlines()
        assert lines[:3] == ["mode ARMED", "mode DISARMED", "SET_GAINS l: OK"]
        assert lines[3] == "gains l: kp 40.1234 ki 300.0000 awc_gain 8.0000 (e4 401234 3000000 80000) read back bit-exact"
        assert lines[4:] == ["link lost: %s: device disconnected (reconnect when it is back)" % url]
    finally:
        robot.close()


def test_default_port_is_the_one_usb_port_or_one_line(monkeypatch, capsys):
    assert ports.default_port(["/dev/ttyUSB0"]) == "/dev/ttyUSB0"
    with pytest.raises(ports.DdrError, match="several USB serial ports found \\(/dev/ttyUSB0, /dev/ttyUSB1\\)"):
        ports.default_port(["/dev/ttyUSB0", "/dev/ttyUSB1"])
    monkeypatch.setattr(ports, "usb_ports", lambda: [])
    assert main(["console"]) == 2
    err = capsys.readouterr().err
    assert err == "ddr: error: no USB serial port found: plug the board in, or give --port URL (e.g. /dev/ttyUSB0, " \
                  "COM3, socket://robot:2323)\n"
    assert main(["monitor"]) == 2


def test_the_ddr_console_command_reads_stdin(robot):
    """The installed entry point, as a user pipes a script into it (it sends its own HEARTBEATs: each lets the
    stepped slave run two ticks, which changes nothing these commands read)."""
    proc = subprocess.run([sys.executable, "-m", "ddr.cli", "console", "--port", robot.path],
                          input="gains r\nbogus\n", capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == ("> gains r\ngains r: kp 45.0000 ki 375.0000 awc_gain 8.0000 (e4 450000 3750000 80000)\n"
                           "> bogus\nerror: unknown command 'bogus' (help lists them)\n")
    assert proc.stderr == ""
