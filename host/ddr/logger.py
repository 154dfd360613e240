# `ddr log`: the slave's TELEMETRY to the telemetry CSV of BRIEF section 7, and the one CSV writer every bench log
# uses (`ddr bench-motor` on a port, `ddr sim bench-motor` in the simulator).
#
# The file: comment lines ('#') with the port and the settings read from the board, one header row, one row per
# TELEMETRY frame (t_s from the slave's own clock, 0 at the first row), then a comment saying how the log ended.
# seq_gap is how many frames the slave sent that never arrived before this row (its sequence numbers are shared by
# every frame it sends, so a lost HEARTBEAT counts too); a gap of TELEMETRY shows as a jump in t_s as well.
# Every row is flushed as it is written: Ctrl-C, a full disk or a lost link keep every row already received.
# The log's length is counted in telemetry (--duration in the slave's seconds, or frames), not in the host's
# wall clock, so a test that steps the simulated slave gets exactly the same file on any machine.
import csv
import datetime
import queue
import sys
import time

from common import host_messages as H
from common import messages as M
from ddr import gains as board
from ddr import wire_text
from ddr.errors import DdrError

COLUMNS = ("t_s", "setpoint_l", "setpoint_r", "omega_l", "omega_r", "duty_l", "duty_r", "count_l", "count_r",
           "mode", "flags", "seq_gap")
T_MS_WRAP = 1 << 30  # TELEMETRY.t_ms is masked to 30 bits (slave/node.py)
SILENCE_S = 1.0  # no telemetry for this long (host clock) is a lost link: the slave sends it at 50 Hz in every mode


class OutputError(DdrError):
    exit_code = 1  # a full disk or an unwritable output: as every ddr command ends on one


class LinkLost(DdrError):
    pass


class TelemetryCsv:
    """Comment lines, the header row, then rows; each line flushed. OutputError (one line) if the stream fails."""

    def __init__(self, stream, name, comments=(), extra_columns=()):
        self.stream = stream
        self.name = name  # for messages: the path, or "stdout"
        self.columns = COLUMNS + tuple(extra_columns)
        self.rows = 0
        self._csv = csv.writer(stream, lineterminator="\n")
        for line in comments:
            self.comment(line)
        self._put(self._csv.writerow, self.columns)

    def _put(self, fn, arg):
        try:
            fn(arg)
            self.stream.flush()
        except BrokenPipeError:
            raise  # the reader went away (`| head`): not a failure of this log
        except OSError as exc:
            raise OutputError("cannot write %s: %s (%d rows kept)" % (self.name, exc.strerror or exc, self.rows)) \
                from None

    def comment(self, text):
        self._put(self.stream.write, "# %s\n" % text)

    def row(self, values):
        """values in column order: t_s (s), setpoints and speeds (rad/s), duties, counts (ints), mode (int), flags
        (int), seq_gap (int), then the extra columns."""
        cells = [("%.6f" % values[0]).rstrip("0").rstrip(".")]
        cells += ["%.6g" % v for v in values[1:5]]
        cells += ["%d" % v for v in values[5:9]]
        cells += [wire_text.mode_name(values[9]), wire_text.flag_names(values[10]), "%d" % values[11]]
        cells += ["%.6g" % v for v in values[12:]]
        self._put(self._csv.writerow, cells)
        self.rows += 1


def open_output(path):
    """(stream, name) for a path or '-' (stdout); the path is checked and opened before the board is touched."""
    if path == "-":
        return sys.stdout, "stdout"
    board.check_output(path)
    try:
        return open(path, "w", newline="", encoding="utf-8"), path
    except OSError as exc:
        raise OutputError("cannot write %s: %s" % (path, exc.strerror)) from None


MASTER_LINK = ("%s is the master's host link; log and bench-motor talk to the slave: its USB port, or ddr sim "
               "serve's pty")


def refuse_master(link, port):
    """DdrError (one line) if the master's host link said HELLO on this link: it relays GET_CONFIG but sends no
    TELEMETRY and refuses unsigned moves."""
    if any(m.msg_id == H.HELLO for m in list(getattr(link, "inbox", ()))):
        raise DdrError(MASTER_LINK % port)


def settings_comments(link, port):
    """The header's comment lines: what was logged, from where, and the settings read from the board (the slave
    answers GET_GAINS and GET_CONFIG only while DISARMED: otherwise the header says so). DdrError first if port
    is the master's host link."""
    if port.startswith("socket://"):  # the master says HELLO again when asked (pyserial's open() may drop its first)
        try:
            link.send(H.HELLO, (0, 0, 0, 0, 0), sign=False)  # (the slave counts it as an unknown frame, no more)
        except DdrError:
            pass  # the reads below say what is wrong with the link
    try:
        lines = _settings_comments(link, port)
    except DdrError:
        refuse_master(link, port)
        raise
    refuse_master(link, port)
    return lines


def _settings_comments(link, port):
    lines = ["ddr telemetry log of the slave on %s" % port,
             "host_start_utc: %s" % datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
             "firmware: protocol version 1 (the slave reports no build version)"]
    try:
        cfg = board.read_config(link)
        lines.append("config: " + board.describe_config(cfg))
        for side, e4 in board.read_gains(link).items():
            lines.append("gains_%s: %s" % (side, board.describe_gains(e4)))
    except DdrError as exc:
        if "answers only while DISARMED" not in str(exc):
            raise
        lines.append("config and gains: not read (%s)" % exc)
    lines.append("units: t_s s (the slave's clock, 0 at the first row), setpoint and omega rad/s, duty -1023..1023, "
                 "counts in the decode mode's counts; mode and flags by name; seq_gap: frames lost before the row")
    return lines


def attach(link):
    """A queue that receives every message the link gets from now on (in order, none dropped)."""
    q = queue.SimpleQueue()
    chained = link.on_message

    def on_message(msg):
        chained(msg)
        q.put(msg)

    link.on_message = on_message
    return q


def link_error(link):
    """Why the link's reader stopped (a closed port, an unplugged cable), or None while it runs."""
    err = getattr(link, "error", None)
    thread = getattr(link, "_thread", None)
    if err is None and thread is not None and not thread.is_alive() and getattr(link, "_running", False):
        err = "the reader stopped"
    return err


class Recorder:
    """Messages in, rows out: t_s from the slave's clock, sequence gaps, ERROR frames as comments; done once the
    log holds `frames` rows or the next row would be at or past `duration_s`."""

    def __init__(self, writer, duration_s=None, frames=None):
        self.writer = writer
        self.duration_s = duration_s
        self.frames = frames
        self.done = False
        self.t_s = None  # the last row's
        self.lost = 0  # frames missing in the slave's sequence
        self._gap = 0
        self._last = None  # (seq, msg_id) of the last frame
        self._t_ms = None

    def feed(self, msg):
        if self.done:
            return
        if self._last is not None:
            if (msg.seq, msg.msg_id) == self._last:
                return  # a link duplicate: the same frame again
            gap = (msg.seq - self._last[0] - 1) & 0xFF
            self._gap += gap
            self.lost += gap
        self._last = (msg.seq, msg.msg_id)
        if msg.msg_id == M.ERROR:
            code, detail, count = msg.values
            self.writer.comment("slave ERROR %s (code %d, detail %d, count %d) after t_s %s" % (
                wire_text.error_name(code), code, detail, count, "-" if self.t_s is None else "%g" % self.t_s))
        if msg.msg_id != M.TELEMETRY:
            return
        v = msg.values
        if self._t_ms is None:
            t = 0.0
        else:
            dt_ms = (v[0] - self._t_ms) % T_MS_WRAP
            if dt_ms == 0 or dt_ms > T_MS_WRAP // 2:  # its clock went back: the slave restarted
                self.writer.comment("the slave's clock went back (it restarted?): t_s goes on by 20 ms")
                dt_ms = 20
            t = self.t_s + dt_ms / 1000.0
        if self.duration_s is not None and t >= self.duration_s - 1e-9:
            self.done = True
            return
        self._t_ms = v[0]
        self.t_s = t
        self.writer.row((t, v[1] / 100.0, v[2] / 100.0, v[3] / 100.0, v[4] / 100.0, v[7], v[8], v[5], v[6], v[9],
                         v[10], self._gap))
        self._gap = 0
        if self.frames is not None and self.writer.rows >= self.frames:
            self.done = True


def drain(link, source, rec, block_s=0.0):
    """Feed the recorder what has arrived (waiting up to block_s for the first); True if any TELEMETRY came."""
    got = False
    timeout = block_s
    while not rec.done:
        try:
            msg = source.get(timeout=timeout) if timeout > 0 else source.get_nowait()
        except queue.Empty:
            return got
        timeout = 0.0
        got = got or msg.msg_id == M.TELEMETRY
        rec.feed(msg)
    return got


def record(link, source, rec, silence_s=SILENCE_S, clock=time.monotonic):
    """Until the recorder is done; LinkLost if the link fails or falls silent (after every row it delivered)."""
    heard = clock()
    while not rec.done:
        if drain(link, source, rec, 0.05):
            heard = clock()
            continue
        err = link_error(link)
        if err:
            raise LinkLost("the link to the slave failed: %s" % err)
        if clock() - heard > silence_s:
            raise LinkLost("no telemetry for %g s: the link is lost (unplugged, or the slave reset?)" % silence_s)


def summary(rec):
    return "%d rows, %s s of telemetry, %d frames missing" % (
        rec.writer.rows, "0" if rec.t_s is None else "%g" % rec.t_s, rec.lost)


def finish(writer, stream, how):
    """The closing comment (best effort: the disk may be what failed), then the stream closed (not stdout)."""
    try:
        writer.comment("end: %s" % how)
    except OutputError:
        pass
    close(stream)


def close(stream):
    if stream is sys.stdout:
        try:
            stream.flush()
        except OSError:
            pass
        return
    try:
        stream.close()
    except OSError:
        pass


def run(port, out, duration_s=None, frames=None, silence_s=SILENCE_S, link=None):
    """`ddr log`: returns the exit status; every failure is one line on stderr (or a DdrError)."""
    from ddr.link import SerialLink

    if duration_s is None and frames is None:
        duration_s = float("inf")  # until Ctrl-C
    if out != "-":
        board.check_output(out)
    own = link is None
    stream = writer = rec = None
    name = "stdout" if out == "-" else out
    report = sys.stderr if out == "-" else sys.stdout
    try:
        if own:
            link = SerialLink(port)
        comments = settings_comments(link, port)  # only reads: the board is not changed
        source = attach(link)
        stream, name = open_output(out)
        limits = (["%g s of telemetry" % duration_s] if duration_s not in (None, float("inf")) else []) + (
            ["%d rows" % frames] if frames is not None else [])
        writer = TelemetryCsv(stream, name, comments + ["limit: %s" % (", ".join(limits) or "until Ctrl-C")])
        rec = Recorder(writer, duration_s, frames)
        record(link, source, rec, silence_s)
        finish(writer, stream, summary(rec))
        print("logged %s to %s" % (summary(rec), name), file=report)
        return 0
    except KeyboardInterrupt:
        if writer is not None:
            finish(writer, stream, "interrupted (Ctrl-C): " + summary(rec))
        elif stream is not None:
            close(stream)
        print("ddr: interrupted: %s kept in %s" % (summary(rec) if rec else "0 rows", name), file=sys.stderr)
        return 130
    except BrokenPipeError:  # `ddr log --out - | head`: the reader has what it wanted
        _quiet_stdout()
        return 128 + 13  # as every ddr command ends on a closed pipe: as a process SIGPIPE killed
    except LinkLost as exc:
        finish(writer, stream, "link lost: %s: %s" % (exc, summary(rec)))
        raise DdrError("%s; %s kept in %s" % (exc, summary(rec), name)) from None
    except DdrError:
        if writer is not None:
            finish(writer, stream, "failed: " + summary(rec))
        elif stream is not None:
            close(stream)
        raise
    finally:
        if own and link is not None:
            link.close()


def _quiet_stdout():
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
