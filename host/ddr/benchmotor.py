# `ddr bench-motor` and `ddr sim bench-motor`: an open-loop duty profile (ddr.experiments) on the motors, logged
# to the telemetry CSV by ddr.logger's writer. On a port it runs through the slave's BENCH mode: SET_MODE BENCH,
# then SET_DUTY every refresh_s (well inside its ttl, so the slave never lets go mid-profile, and at every level
# change), and at the end, on Ctrl-C and on any error SET_DUTY 0 and SET_MODE DISARMED. If the link itself is
# gone the slave stops on its own: a SET_DUTY older than its ttl drives no motor (slave/node.py).
import sys
import time

from common import messages as M
from ddr import gains as board
from ddr import logger
from ddr.errors import DdrError
from ddr.link import LinkError

SIDES = {"l": (1, 0), "r": (0, 1), "both": (1, 1)}
TTL_MS = 300  # the longest the slave honours (docs/protocol.md)
REFRESH_S = 0.1  # a third of the ttl: two commands may be lost before the slave lets go
REFRESH_MIN_S = 0.02
STOP_WAIT_S = 1.0  # for the telemetry that shows the slave DISARMED after the stop


class WallPace:
    """The host's clock: the profile runs in real time."""

    def start(self):
        self._t0 = time.monotonic()

    def now(self):
        return time.monotonic() - self._t0

    def sleep_until(self, t_s):
        left = t_s - self.now()
        if left > 0:
            time.sleep(left)

    def settle(self):
        pass


def check_timing(ttl_ms, refresh_s):
    if not isinstance(ttl_ms, int) or not 1 <= ttl_ms <= TTL_MS:
        raise DdrError("--ttl-ms must be 1 to %d ms (the slave caps a command's life at %d ms), not %r" % (
            TTL_MS, TTL_MS, ttl_ms))
    if not REFRESH_MIN_S <= refresh_s <= ttl_ms / 2000.0:
        raise DdrError("--refresh must be %g s to half the ttl (%g s), not %r: a command must be renewed before "
                       "the slave lets it go" % (REFRESH_MIN_S, ttl_ms / 2000.0, refresh_s))


def command_times(profile, refresh_s):
    """When SET_DUTY goes out: every refresh_s, and at every level change (so a step is applied when it is due)."""
    times = []
    t = 0.0
    end = profile.duration_s
    k = 1
    while t < end - 1e-9:
        times.append(t)
        boundary = k * profile.hold_s
        while boundary <= t + 1e-9:
            k += 1
            boundary = k * profile.hold_s
        t = min(t + refresh_s, boundary)
    times.append(end)  # the last command: the profile's end (duty 0 from then on)
    return times


def stop(link):
    """SET_DUTY 0 then DISARMED; None once the slave acknowledged it (or is ESTOPPED/FAILSAFE: motors off),
    else a line saying the stop was not acknowledged."""
    try:
        link.send(M.SET_DUTY, (0, 0, TTL_MS))
    except LinkError:
        pass  # DISARMED stops them too; if that fails as well, the ttl does
    try:
        link.request(M.SET_MODE, (M.DISARMED, 0))
    except LinkError as exc:
        mode = board.board_mode(link, 0.0)
        if mode in (M.ESTOPPED, M.FAILSAFE):
            return None  # the motors are off in both
        return ("the stop was not acknowledged (%s): the slave's watchdog stops the motors within %d ms of the "
                "last SET_DUTY" % (exc, TTL_MS))
    return None


def run(link, port, profile, side, out, pace=None, ttl_ms=TTL_MS, refresh_s=REFRESH_S,
        silence_s=logger.SILENCE_S):
    """The profile on the slave behind `link`, logged to `out`; returns the exit status (0, or 130 on Ctrl-C).
    DdrError for a failure, after the motors are stopped."""
    check_timing(ttl_ms, refresh_s)
    sides = SIDES[side]
    if out != "-":
        board.check_output(out)
    pace = pace or WallPace()
    comments = logger.settings_comments(link, port)  # only reads: the board is not changed
    comments += ["experiment: " + profile.summary, "side: %s (%s)" % (side, {"l": "left motor only", "r": "right "
                 "motor only", "both": "both motors"}[side]),
                 "commands: SET_MODE BENCH, SET_DUTY every %g s and at each level change, ttl %d ms" % (
                     refresh_s, ttl_ms)]
    source = logger.attach(link)
    stream, name = logger.open_output(out)
    report = sys.stderr if stream is sys.stdout else sys.stdout
    writer = rec = None
    failure = None
    interrupted = False
    piped = False
    moved = False
    try:
        writer = logger.TelemetryCsv(stream, name, comments)
        rec = logger.Recorder(writer)
        moved = True  # from here on, whatever happens, the motors are stopped
        link.request(M.SET_MODE, (M.BENCH, 0))
        pace.start()
        heard = time.monotonic()
        for t in command_times(profile, refresh_s):
            pace.sleep_until(t)
            u = profile.duty_at(t)
            try:
                link.send(M.SET_DUTY, (u * sides[0], u * sides[1], ttl_ms))
            except LinkError as exc:
                raise logger.LinkLost("the link to the slave failed: %s" % exc) from None
            if logger.drain(link, source, rec):
                heard = time.monotonic()
            err = logger.link_error(link)
            if err:
                raise logger.LinkLost("the link to the slave failed: %s" % err)
            if time.monotonic() - heard > silence_s:
                raise logger.LinkLost("no telemetry for %g s: the link is lost" % silence_s)
    except KeyboardInterrupt:
        interrupted = True
    except BrokenPipeError:  # `--csv - | head`: the reader has what it wanted; the motors are stopped all the same
        logger._quiet_stdout()
        piped = True
    except DdrError as exc:
        failure = exc
    finally:
        note = stop(link) if moved else None
        if writer is not None:
            pace.settle()
            _drain_until_disarmed(link, source, rec)
    stopped = (", " + note if note else ", the motors were stopped") if moved else ", nothing was sent to the motors"
    how = "interrupted (Ctrl-C)" if interrupted else "failed: %s" % failure if failure else "done"
    if writer is not None:
        logger.finish(writer, stream, "%s%s: %s" % (how, stopped, logger.summary(rec)))
    else:
        logger.close(stream)
    kept = "%s kept in %s" % (logger.summary(rec) if rec else "0 rows", name)
    if failure is not None:
        if isinstance(failure, logger.OutputError):  # (exit 1, as every ddr command on a full disk)
            raise logger.OutputError("%s%s" % (failure, stopped))
        raise DdrError("%s%s; %s" % (failure, stopped, kept))
    if piped:
        return 128 + 13
    if interrupted:
        print("ddr: interrupted%s; %s" % (stopped, kept), file=sys.stderr)
        return 130
    if note:
        raise DdrError("%s; %s" % (note[0].upper() + note[1:], kept))
    print("wrote %s: %s experiment, %s, side %s" % (name, profile.name, logger.summary(rec), side), file=report)
    return 0


def _drain_until_disarmed(link, source, rec):
    """The rows still on their way, up to the first that shows the slave out of BENCH (best effort)."""
    deadline = time.monotonic() + STOP_WAIT_S
    try:
        while time.monotonic() < deadline:
            try:
                msg = source.get(timeout=max(0.0, deadline - time.monotonic()))
            except Exception:  # queue.Empty
                return
            rec.feed(msg)
            if msg.msg_id == M.TELEMETRY and msg.values[9] != M.BENCH:
                return
    except DdrError:
        return  # the disk that failed: the rows before it are kept


def run_port(port, profile, side, out, ttl_ms=TTL_MS, refresh_s=REFRESH_S, silence_s=logger.SILENCE_S):
    """`ddr bench-motor`: every argument checked before the port is opened."""
    from ddr.link import SerialLink

    check_timing(ttl_ms, refresh_s)
    if out != "-":
        board.check_output(out)
    link = SerialLink(port)
    try:
        return run(link, port, profile, side, out, ttl_ms=ttl_ms, refresh_s=refresh_s, silence_s=silence_s)
    finally:
        link.close()


def run_sim(profile, side, out, motors=None, seed=0, noise=0.02, model_name=None):
    """`ddr sim bench-motor`: the profile on the simulated motors (the velocity loop's firmware, duty held at each
    tick), one row per control tick, the same CSV as a real run plus the true wheel speeds."""
    from sim.slave_sim import SlaveSim
    from slave import config
    from slave.pi import awc_from_name
    from slave.store import gains_to_e4

    if not 0.0 <= noise <= 50.0:
        raise DdrError("--noise %g rad/s per tick is beyond any motor; give 0 to about 1" % noise)
    if out != "-":
        board.check_output(out)
    try:
        sim = SlaveSim(motors=motors, seed=seed, noise_rad_s=noise)
    except ValueError as exc:
        raise DdrError("bad motor model: %s" % exc) from None
    sides = SIDES[side]

    def duties(t):
        u = profile.duty_at(t)
        return (u * sides[0], u * sides[1])

    trace = sim.run(profile.duration_s, duties=duties)
    c = config.merged({})
    cfg = {"decode": c["decode"], "estimator": 1 if c["estimator"] == "pll" else 0, "ma_window": c["ma_window"],
           "loop_hz": c["loop_hz"], "awc": awc_from_name(c["awc"]), "pll_bw_dr_s": int(round(c["pll_bandwidth"] * 10)),
           "duty_limit": c["duty_limit"], "deadzone": c["deadzone_comp"]}
    comments = ["ddr telemetry log of the simulated slave (ddr sim bench-motor, seed %d, motors %s, noise %g rad/s "
                "per tick)" % (seed, model_name or "the placeholders", noise),
                "config: " + board.describe_config(cfg)]
    comments += ["gains_%s: %s" % (s, board.describe_gains(gains_to_e4(c["gains_" + s]))) for s in ("l", "r")]
    comments += ["units: t_s s (each control tick's time from the start of the run), setpoint and omega rad/s, duty -1023..1023, "
                 "counts in the decode mode's counts; mode and flags by name; seq_gap: frames lost before the row; "
                 "omega_true rad/s: the simulated wheels' true speeds",
                 "experiment: " + profile.summary, "side: " + side,
                 "one row per control tick (the simulator has no link: each tick's duty held by the loop itself)"]
    stream, name = logger.open_output(out)
    writer = None
    try:
        writer = logger.TelemetryCsv(stream, name, comments, extra_columns=("omega_true_l", "omega_true_r"))
        cols = [trace[c] for c in trace.columns]
        for k in range(trace.n):
            r = [col[k] for col in cols]
            writer.row(r[:5] + [int(v) for v in r[5:9]] + [M.BENCH, 0, 0] + r[9:])
        writer.comment("end: done: %d rows, %g s" % (writer.rows, profile.duration_s))
    finally:
        logger.close(stream)
    report = sys.stderr if stream is sys.stdout else sys.stdout
    print("wrote %s: %s experiment, %d rows, %.1f s, side %s" % (name, profile.name, trace.n, profile.duration_s,
                                                                   side), file=report)
    return 0
