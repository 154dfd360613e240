# ddr log: the telemetry CSV exactly (columns, header comments, rows, gap records), against synthetic frames and
# against the simulated slave over a real pty (stepped: the log's length is counted in the slave's telemetry
# time, so no test waits on the wall clock); a full disk, a lost link and Ctrl-C keep every row received.
import io
import re
import threading

import pytest

from common import messages as M
from ddr import logger, sysid
from ddr.errors import DdrError
from ddr.link import Message, SerialLink
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim

HEADER_ROW = "t_s,setpoint_l,setpoint_r,omega_l,omega_r,duty_l,duty_r,count_l,count_r,mode,flags,seq_gap"


def tlm(seq, t_ms, sp=(0, 0), w=(0, 0), counts=(0, 0), duty=(0, 0), mode=M.DISARMED, flags=0):
    return Message(M.TELEMETRY, seq, 0, (t_ms,) + sp + w + counts + duty + (mode, flags), 0.0)


def test_rows_gaps_duplicates_and_errors_exactly():
    out = io.StringIO()
    w = logger.TelemetryCsv(out, "mem", ["a comment"])
    rec = logger.Recorder(w, frames=4)
    for msg in [tlm(10, 1000, sp=(1234, -1234), w=(1200, -1199), counts=(5, -5), duty=(512, -512), mode=M.ARMED,
                    flags=M.FLAG_SATURATED | M.FLAG_STALE_COMMAND),
                tlm(10, 1000),  # a link duplicate: not a row
                Message(M.HEARTBEAT, 11, 0, (5, M.ARMED, 0, 0), 0.0),
                tlm(12, 1020, mode=M.BENCH),
                Message(M.ERROR, 15, 0, (4, 3, 7), 0.0),  # seq 13 and 14 lost
                tlm(17, 1080, mode=M.FAILSAFE, flags=M.FLAG_LINK_LOST),  # 16 lost: 3 frames missing since the last row
                tlm(18, 1100),
                tlm(19, 5)]:  # beyond the 4 rows: not written
        rec.feed(msg)
    assert rec.done and rec.lost == 3
    assert out.getvalue() == (
        "# a comment\n" + HEADER_ROW + "\n"
        "0,12.34,-12.34,12,-11.99,512,-512,5,-5,ARMED,STALE_COMMAND|SATURATED,0\n"
        "0.02,0,0,0,0,0,0,0,0,BENCH,none,0\n"
        "# slave ERROR MISSED_EDGES (code 4, detail 3, count 7) after t_s 0.02\n"
        "0.08,0,0,0,0,0,0,0,0,FAILSAFE,LINK_LOST,3\n"
        "0.1,0,0,0,0,0,0,0,0,DISARMED,none,0\n")


def test_t_s_runs_across_the_slaves_30_bit_clock_wrap_and_notes_a_restart():
    out = io.StringIO()
    rec = logger.Recorder(logger.TelemetryCsv(out, "mem"))
    for k, t_ms in enumerate([(1 << 30) - 20, 0, 20, 5]):  # wraps, then goes back (the slave restarted)
        rec.feed(tlm(k, t_ms))
    lines = out.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines if not ln.startswith(("#", "t_s"))] == ["0", "0.02", "0.04", "0.06"]
    assert "# the slave's clock went back (it restarted?): t_s goes on by 20 ms" in lines


def test_duration_is_counted_in_telemetry_time():
    out = io.StringIO()
    rec = logger.Recorder(logger.TelemetryCsv(out, "mem"), duration_s=0.05)
    for k in range(10):
        rec.feed(tlm(k, 100 + 20 * k))
    assert rec.done and rec.writer.rows == 3  # t_s 0, 0.02, 0.04: the row at 0.06 is past 0.05


# over a real pty ----------------------------------------------------------------------------------------------------

@pytest.fixture
def robot(pty_slave):
    return pty_slave(noise_rad_s=0.0)


def unplug(ep):
    """The endpoint goes (an unplugged cable); once only: PtyEndpoint.close is not idempotent."""
    ep.close()
    ep.unplugged = True


def drive(ep, fn, step_s=0.02, limit=2000, between=None, advance_timeout_s=60.0):
    """fn() in a thread while the simulated slave is stepped; returns fn's result (or raises its exception)."""
    box = {}

    def target():
        try:
            box["result"] = fn()
        except BaseException as exc:  # handed to the test
            box["error"] = exc

    t = threading.Thread(target=target)
    t.start()
    for k in range(limit):
        if not t.is_alive():
            break
        if between is not None and between(k):
            break
        ep.advance(step_s, timeout_s=advance_timeout_s)
    t.join(60.0)
    assert not t.is_alive(), "the logger did not finish"
    if "error" in box:
        raise box["error"]
    return box["result"]


def data_rows(text):
    lines = text.splitlines()
    i = lines.index(HEADER_ROW)
    return [ln.split(",") for ln in lines[i + 1:] if not ln.startswith("#")]


def received_all(link, ep):
    """Wait (on the reader thread, not on time) until the telemetry the stopped simulation sent last is in."""
    t_ms = ep.sim.t_us / 1000.0 - 25.0
    assert link.wait_for(lambda m: m.msg_id == M.TELEMETRY and m.values[0] >= t_ms, 10.0, past=True)


EXPECTED_HEADER = [
    "# ddr telemetry log of the slave on {port}",
    None,  # host_start_utc: the host's clock
    "# firmware: protocol version 1 (the slave reports no build version)",
    "# config: decode x1, estimator ma, ma_window 2 ticks, loop 100 Hz, awc static, pll_bandwidth 45 rad/s, "
    "duty_limit 1023, deadzone_comp 0 duty",
    "# gains_l: kp 45 duty per rad/s, ki 375 duty per rad, awc_gain 8 /s (x 10^4: 450000 3750000 80000)",
    "# gains_r: kp 45 duty per rad/s, ki 375 duty per rad, awc_gain 8 /s (x 10^4: 450000 3750000 80000)",
    "# units: t_s s (the slave's clock, 0 at the first row), setpoint and omega rad/s, duty -1023..1023, counts in "
    "the decode mode's counts; mode and flags by name; seq_gap: frames lost before the row",
]


def test_log_over_a_pty_exactly(robot, tmp_path):
    ep, link, path = robot
    ep.advance(0.2)  # past the boot's ERROR (running on defaults): the log then holds telemetry rows only
    out = tmp_path / "log.csv"
    assert drive(ep, lambda: logger.run(path, str(out), duration_s=0.51, link=link, silence_s=60.0)) == 0
    lines = out.read_text().splitlines()
    header = [h.format(port=path) if h else None for h in EXPECTED_HEADER] + ["# limit: 0.51 s of telemetry"]
    assert len(lines) == len(header) + 1 + 26 + 1
    for got, want in zip(lines, header):
        assert got == want if want else re.fullmatch(r"# host_start_utc: \d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", got)
    assert lines[len(header)] == HEADER_ROW
    rows = data_rows(out.read_text())
    assert len(rows) == 26  # t_s 0 .. 0.50, one TELEMETRY every 20 ms
    t = [float(r[0]) for r in rows]
    assert t[0] == 0.0 and 0.49 <= t[-1] <= 0.51
    assert all(round((b - a) * 1000) in (19, 20, 21) for a, b in zip(t, t[1:]))  # whole ms of the slave's clock
    assert all(r[1:] == ["0"] * 8 + ["DISARMED", "CONFIG_DEFAULTS", "0"] for r in rows)  # a fresh board, still
    assert lines[-1] == "# end: 26 rows, %g s of telemetry, 0 frames missing" % t[-1]


def test_frames_limit_and_stdout(robot, capsys):
    ep, link, path = robot
    assert drive(ep, lambda: logger.run(path, "-", frames=60, link=link, silence_s=60.0)) == 0
    cap = capsys.readouterr()
    assert len(data_rows(cap.out)) == 60
    assert cap.err.startswith("logged 60 rows")


def test_sysid_reads_the_log_as_is(robot, tmp_path):
    ep, link, path = robot
    out = tmp_path / "log.csv"
    drive(ep, lambda: logger.run(path, str(out), frames=60, link=link, silence_s=60.0))
    rec = sysid.read_csv(str(out))
    assert len(rec.t) == 60 and rec.t[0] == 0.0 and rec.counts is not None


def test_a_gap_is_recorded_on_the_row_after_it(robot):
    ep, link, path = robot
    comments = logger.settings_comments(link, path)
    source = logger.attach(link)
    out = io.StringIO()
    rec = logger.Recorder(logger.TelemetryCsv(out, "mem", comments))
    ep.advance(0.2)
    ep.sim.up.disconnect()  # 100 ms of the slave's frames never arrive
    ep.advance(0.1)
    ep.sim.up.reconnect()
    ep.advance(0.2)
    received_all(link, ep)
    unplug(ep)  # then the link ends: the log stops after every row that arrived
    with pytest.raises(logger.LinkLost, match="the link to the slave failed"):
        logger.record(link, source, rec, silence_s=60.0)
    rows = data_rows(out.getvalue())
    gaps = [(k, int(r[-1])) for k, r in enumerate(rows) if r[-1] != "0"]
    assert len(gaps) == 1
    k, gap = gaps[0]
    t = [float(r[0]) for r in rows]
    missing_rows = round((t[k] - t[k - 1]) / 0.02) - 1
    assert missing_rows >= 5  # the 100 ms of telemetry
    assert missing_rows <= gap <= missing_rows + 3  # and what else went out then (HEARTBEAT, LINK_STATS, ERROR)
    assert rec.lost == gap
    assert all(round((b - a) * 1000) in (19, 20, 21) for a, b in zip(t[:k], t[1:k]))


def test_a_full_disk_is_one_line_and_a_failure(robot):
    ep, link, path = robot
    with pytest.raises(DdrError, match=r"^cannot write /dev/full: No space left on device \(0 rows kept\)$") as e:
        drive(ep, lambda: logger.run(path, "/dev/full", frames=5, link=link, silence_s=60.0))
    assert getattr(e.value, "exit_code", 2) == 1  # ddr's exit on an output it could not write, as everywhere


class FillsUp(io.StringIO):
    """A file that takes `lines` lines besides comments, then reports a full disk."""

    def __init__(self, lines):
        super().__init__()
        self.left = lines
        self.kept = ""  # what reached the disk (readable after close)

    def write(self, s):
        if self.left <= 0:
            raise OSError(28, "No space left on device")
        if not s.startswith("#"):
            self.left -= s.count("\n")
        self.kept += s
        return super().write(s)


def test_a_disk_filling_mid_log_keeps_the_rows_written(robot):
    ep, link, path = robot
    source = logger.attach(link)
    out = FillsUp(1 + 10)  # the header row and 10 rows
    rec = logger.Recorder(logger.TelemetryCsv(out, "mem"))
    ep.advance(0.5)
    received_all(link, ep)
    with pytest.raises(logger.OutputError, match=r"cannot write mem: No space left on device \(10 rows kept\)"):
        logger.record(link, source, rec, silence_s=60.0)
    assert len(data_rows(out.getvalue())) == 10


def test_a_lost_link_keeps_every_row_and_exits_with_one_line(robot, tmp_path):
    ep, link, path = robot
    out = tmp_path / "log.csv"

    def cut(k):
        """Once the log holds 5 rows (an event, not a time), the endpoint goes (an unplugged cable)."""
        text = out.read_text() if out.exists() else ""
        if HEADER_ROW in text.splitlines() and len(data_rows(text)) >= 5:
            unplug(ep)
            return True
        return False

    with pytest.raises(DdrError) as err:
        drive(ep, lambda: logger.run(path, str(out), link=link, silence_s=60.0), between=cut)
    text = out.read_text()
    rows = data_rows(text)
    assert rows  # what arrived before the cut
    msg = str(err.value)
    assert "the link to the slave failed" in msg and "%d rows" % len(rows) in msg and str(out) in msg
    assert "\n" not in msg
    assert text.splitlines()[-1].startswith("# end: link lost: ")


def test_ctrl_c_keeps_the_rows_and_exits_130(robot, tmp_path, monkeypatch, capsys):
    ep, link, path = robot
    out = tmp_path / "log.csv"
    feed = logger.Recorder.feed

    def interrupted(self, msg):  # Ctrl-C arrives while the 6th row comes in
        if self.writer.rows == 5 and msg.msg_id == M.TELEMETRY:
            raise KeyboardInterrupt
        feed(self, msg)

    monkeypatch.setattr(logger.Recorder, "feed", interrupted)
    assert drive(ep, lambda: logger.run(path, str(out), link=link, silence_s=60.0)) == 130
    assert len(data_rows(out.read_text())) == 5
    assert out.read_text().splitlines()[-1].startswith("# end: interrupted (Ctrl-C): 5 rows")
    err = capsys.readouterr().err.strip()
    assert err.startswith("ddr: interrupted: 5 rows") and str(out) in err and "\n" not in err


def test_the_cli_refuses_a_missing_folder_before_opening_the_port(tmp_path, capsys):
    from ddr.cli import main

    assert main(["log", "--port", "/dev/nonexistent-port", "--out", str(tmp_path / "no" / "x.csv")]) == 2
    assert capsys.readouterr().err.strip() == "ddr: error: cannot write %s: no folder %s" % (
        tmp_path / "no" / "x.csv", tmp_path / "no")


def test_log_over_localhost_tcp(tmp_path):
    """The same log through `ddr sim serve --tcp`'s endpoint: a socket:// URL instead of the pty."""
    ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json"), noise_rad_s=0.0), tcp_port=0)
    ep.start()
    url = ep.tcp.url
    assert url.startswith("socket://127.0.0.1:")
    link = SerialLink(url, ack_timeout_s=2.0, retries=1)
    try:
        out = tmp_path / "tcp.csv"
        assert drive(ep, lambda: logger.run(url, str(out), frames=30, link=link, silence_s=5.0),
                     advance_timeout_s=5.0) == 0
        text = out.read_text()
        assert text.startswith("# ddr telemetry log of the slave on %s\n" % url)
        assert "# gains_l: kp 45 duty per rad/s, ki 375 duty per rad, awc_gain 8 /s (x 10^4: 450000 3750000 80000)" \
            in text.splitlines()
        assert len(data_rows(text)) == 30
    finally:
        link.close()
        ep.close()
