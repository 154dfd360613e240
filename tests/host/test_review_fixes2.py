# The second review's defects, one test each: both endpoints of `sim serve --tcp` hear the slave, --store refuses
# what is not a settings file, temporary folders go away, the master's link refused by log/bench-motor, the UART
# tap split by direction, Ctrl-C/SIGTERM in a scripted console, the firmware's own limits, fresh modes in refusals,
# reconnect keeping the URL that worked. Stepped simulators only: nothing here waits on the wall clock.
import io
import os
import socket

from ddr import console, console_slave
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim

SLOW_ACK = console.open_serial(ack_timeout_s=5.0, retries=1)


def test_the_pty_still_hears_the_slave_while_a_tcp_client_is_connected(tmp_path):
    ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")), tcp_port=0)
    path = ep.start()
    client = socket.create_connection(("127.0.0.1", ep.tcp.port))
    try:
        while ep.tcp.conn is None:  # accepted by the endpoint's thread between two steps
            ep.advance(0.0)
        out = io.StringIO()
        s = console.Session([console_slave.TABLE], SLOW_ACK, path, out=out, sleep=ep.advance, keepalive_hz=0)
        s.connect()
        try:
            assert s.execute("arm") and s.execute("disarm")
        finally:
            s.close()
        assert out.getvalue().splitlines() == ["mode ARMED", "mode DISARMED"]
        client.settimeout(5.0)
        assert client.recv(4096)  # ... and the TCP client heard the same slave
    finally:
        client.close()
        ep.close()


def test_sim_serve_store_refuses_a_folder_and_a_file_that_is_not_slave_settings(tmp_path, capsys):
    from ddr.cli import main
    from slave.store import Store

    assert main(["sim", "serve", "--store", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["ddr: error: --store %s: a folder; give the settings file's name (e.g. %s/slave.json)"
                   % (tmp_path, tmp_path)]
    model = tmp_path / "model.json"
    model.write_text('{"l": {"gain": 1.0}}')
    assert main(["sim", "serve", "--store", str(model)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["ddr: error: --store %s: not a slave settings file (it would be overwritten); give a new file's "
                   "name or one ddr sim serve wrote" % model]
    assert model.read_text() == '{"l": {"gain": 1.0}}'
    good = tmp_path / "slave.json"
    Store(os, str(good)).save({}, {"l": [1, 2, 3], "r": [1, 2, 3]})
    from ddr import serve
    serve._check_settings(str(good))  # the slave's own file is taken
    serve._check_settings(str(tmp_path / "new.json"))  # and a new one


def test_a_simulated_slave_removes_its_temporary_settings_folder():
    sim = SlaveSim(link=True)
    folder = os.path.dirname(sim.store_path)
    assert os.path.basename(folder).startswith("ddr-slave-") and os.path.isdir(folder)
    sim.close()
    assert not os.path.exists(folder)
    ep = PtyEndpoint(SlaveSim(link=True))
    folder = os.path.dirname(ep.sim.store_path)
    ep.start()
    ep.close()
    assert not os.path.exists(folder)  # the endpoint closes its slave
    given = SlaveSim(link=True, store_path="/nonexistent/slave.json")
    given.close()  # a store_path given is the caller's: nothing to remove


def test_the_served_robots_temporary_key_is_said_and_removed():
    from ddr import serve

    key, path, folder = serve.robot_key(None)
    assert len(key) == 32 and os.path.isfile(path) and os.stat(path).st_mode & 0o777 == 0o600
    folder.cleanup()
    assert not os.path.exists(os.path.dirname(path))


def test_sim_serve_robot_says_the_key_is_temporary_and_removes_it_on_sigterm(tmp_path):
    import re
    import subprocess
    import sys

    ddr = os.path.join(os.path.dirname(sys.executable), "ddr")
    p = subprocess.Popen([ddr, "sim", "serve", "--robot", "--tcp", "0", "--pty", "--store", str(tmp_path / "slave.json")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        m = re.search(r"key (\S+) \(temporary: removed when this stops\)", line)
        assert m, line
        assert os.path.isfile(m.group(1))
        assert re.search(r"  slave UART taps: to-slave /dev/pts/\d+ from-slave /dev/pts/\d+ \(read-only; ddr monitor "
                         r"--from master / --from slave\)", line), line
    finally:
        p.terminate()
        p.wait(timeout=10)
    assert not os.path.exists(os.path.dirname(m.group(1)))


def test_log_and_bench_motor_refuse_the_masters_host_link_and_leave_no_file(tmp_path, monkeypatch):
    import sys

    import pytest

    sys.path.insert(0, os.path.dirname(__file__))
    from test_console_master import SteppedRobot

    from ddr import benchmotor, experiments, logger
    from ddr.errors import DdrError
    from ddr.link import SerialLink

    robot = SteppedRobot()
    try:
        for attempt in ("log", "bench"):
            link = SerialLink(robot.url, ack_timeout_s=5.0, retries=1)
            out = tmp_path / ("%s.csv" % attempt)
            try:
                with pytest.raises(DdrError) as err:
                    if attempt == "log":
                        logger.run(robot.url, str(out), frames=5, link=link)
                    else:
                        benchmotor.run(link, robot.url, experiments.step(), "both", str(out))
            finally:
                link.close()
            assert str(err.value) == ("%s is the master's host link; log and bench-motor talk to the slave: its USB "
                                      "port, or ddr sim serve's pty" % robot.url)
            assert not out.exists()
    finally:
        robot.close()


def test_the_robots_uart_taps_one_per_direction_and_monitor_names_each_senders_modes():
    import serial

    from ddr import monitor
    from sim.endpoint import UartTap
    from sim.robot_sim import RobotSim

    r = RobotSim()
    to_slave, from_slave = UartTap(r.slave.down), UartTap(r.slave.up)
    sers = [serial.serial_for_url(t.path, timeout=0.05) for t in (to_slave, from_slave)]
    try:
        r.run(1.5)
        got = {}
        for name, ser, sender in (("to", sers[0], "master"), ("from", sers[1], None)):
            out, err = io.StringIO(), io.StringIO()
            assert monitor.run(ser.port, count=40, duration=2.0, out=out, err=err, ser=ser, sender=sender) == 0
            got[name] = (out.getvalue().splitlines(), err.getvalue())
        lines, err = got["to"]
        beats = [x for x in lines if " HEARTBEAT " in x]
        assert beats and all(" to-slave   HEARTBEAT  " in x and " mode=IDLE fault=none " in x for x in beats), beats
        assert all(" from-slave " not in x for x in lines) and err.endswith("; sequence gaps 0\n"), err
        lines, err = got["from"]
        beats = [x for x in lines if " HEARTBEAT " in x]
        # guessed: a HEARTBEAT before any frame of known direction is "-", those after it the slave's
        assert " -          HEARTBEAT  seq=0 " in beats[0]
        assert beats[1:] and all(" from-slave HEARTBEAT  " in x and " mode=DISARMED " in x for x in beats[1:]), beats
        assert any(" TELEMETRY " in x for x in lines) and err.endswith("; sequence gaps 0\n"), err
    finally:
        to_slave.close()
        from_slave.close()


def test_monitor_counts_sequence_gaps_per_sender():
    from common import messages as M
    from ddr.link import Message
    from ddr.monitor import Senders

    s = Senders()
    for msg_id, seq in ((M.TELEMETRY, 10), (M.SET_SPEED, 200), (M.HEARTBEAT, 11), (M.SET_SPEED, 201),
                        (M.TELEMETRY, 13), (M.HEARTBEAT, 14)):
        s.feed(Message(msg_id, seq, 0, (), 0.0))
    assert s.gaps == {"slave": 1, "master": 0} and s.text() == "sequence gaps 1 (from master 0, from slave 1)"
    fixed = Senders("master")
    assert fixed.feed(Message(M.HEARTBEAT, 1, 0, (), 0.0)) == "master"


def _console_robot(tmp_path):
    import sys

    sys.path.insert(0, os.path.dirname(__file__))
    from test_console import Robot

    return Robot(tmp_path)


def test_ctrl_c_during_speed_for_stops_the_wheels_and_ends_the_script_with_130(tmp_path):
    from common import messages as M
    from ddr import console

    robot = _console_robot(tmp_path)
    calls = []

    def sleep(seconds):  # the wait of `--for`, Ctrl-C on its 5th step
        calls.append(seconds)
        if len(calls) == 5:
            raise KeyboardInterrupt
        robot.ep.advance(seconds)

    out = io.StringIO()
    try:
        rc = console.run([console_slave.TABLE], robot.path, stdin=io.StringIO("arm\nspeed 10 10 --for 6\nstatus\n"),
                         out=out, keepalive_hz=0, open_link=SLOW_ACK, sleep=sleep)
        assert rc == 130
        text = out.getvalue()
        assert "SET_SPEED 0 0: stopped early\ninterrupted\n" in text and "> status" not in text, text
        node = robot.ep.sim.node
        assert [w.setpoint for w in node.loop.wheels] == [0.0, 0.0] and node.mode == M.DISARMED
    finally:
        robot.close()


def test_sigterm_in_a_scripted_console_disarms_before_it_exits(tmp_path):
    import signal

    from common import messages as M
    from ddr import console

    robot = _console_robot(tmp_path)

    class Stdin:
        def isatty(self):
            return False

        def __iter__(self):
            yield "arm\n"
            os.kill(os.getpid(), signal.SIGTERM)  # (handled at once, in this the main thread)
            yield "status\n"

    before = signal.getsignal(signal.SIGTERM)
    out = io.StringIO()
    try:
        rc = console.run([console_slave.TABLE], robot.path, stdin=Stdin(), out=out, keepalive_hz=0,
                         open_link=SLOW_ACK, sleep=robot.ep.advance)
        assert rc == 143
        assert out.getvalue().splitlines() == ["> arm", "mode ARMED", "mode DISARMED"]
        assert robot.ep.sim.node.mode == M.DISARMED
        assert signal.getsignal(signal.SIGTERM) is before
    finally:
        robot.close()


def test_console_checks_config_and_gains_by_the_firmwares_rules_and_names_the_bound(tmp_path):
    robot = _console_robot(tmp_path)
    try:
        rc, out = robot.script("config set ma_window=4\ngains set both 100 1 1\ngains set r 45 2000 8\n")
        assert rc == 1
        assert out.splitlines() == [
            "> config set ma_window=4",
            "error: config set: ma_window must be at most 2 at 100 Hz (a longer average destabilises the loop) (the "
            "slave refuses it: nothing was sent; docs/anti-windup.md)",
            "> gains set both 100 1 1",
            "error: gains set both: gains_l.kp must be at most 55 duty per rad/s (the slave refuses it: nothing was "
            "sent; docs/anti-windup.md)",
            "> gains set r 45 2000 8",
            "error: gains set r: gains_r.ki must be at most 1250 duty per rad with kp 45 and the ma estimator (the "
            "slave refuses it: nothing was sent; docs/anti-windup.md)"]
        assert robot.ep.sim.node.parser.rejected() == 0 and robot.ep.sim.node.overrides.get("ma_window") is None
    finally:
        robot.close()


def test_a_masters_refusal_names_the_mode_seen_after_it_or_says_unknown():
    import sys
    import types

    sys.path.insert(0, os.path.dirname(__file__))
    from test_console_master import SteppedRobot, script

    from ddr import console_master
    from ddr.link import LinkError

    bridge = SteppedRobot()
    try:
        s = bridge.session()
        rc, out = script(s, "stream 20\narm\ngoto 1 0\nestop\ngoto 0 1\n")
        goto = out.split("> goto 0 1\n", 1)[1].splitlines()
        assert goto == ["error: GOTO refused: BAD_STATE (the robot is ESTOP)"], out
    finally:
        bridge.close()

    class Silent:  # a link on which no POSE or HEARTBEAT comes after the refusal
        received = 0
        error = None

        def wait_for(self, pred, timeout_s, seen=None):
            return None

    link = Silent()
    s = types.SimpleNamespace(link=link, require_link=lambda: link, sleep=lambda t: None)
    exc = console_master._refused(s, LinkError("SET_MODE refused: BAD_STATE"))
    assert str(exc) == "SET_MODE refused: BAD_STATE (mode unknown)"


def test_reconnect_to_a_bad_url_keeps_the_last_one_that_worked(tmp_path):
    robot = _console_robot(tmp_path)
    try:
        rc, out = robot.script("reconnect /dev/nonexist\nreconnect\nstatus\n")
        assert rc == 1
        assert replies_of(out, "reconnect /dev/nonexist")[0].startswith("error: ")
        assert replies_of(out, "reconnect") == ["connected to %s" % robot.path]
        assert replies_of(out, "status")[0].startswith("mode DISARMED ")
    finally:
        robot.close()


def replies_of(out, command):
    block = out.split("> " + command + "\n", 1)[1]
    return block.split("\n> ", 1)[0].rstrip("\n").split("\n")
