# `ddr gains push|pull`: the slave's PI and AWC gains to and from a gains file in `ddr tune`'s format, checked by
# the firmware's own rules (slave.config.check_gains) before anything is sent, read back bit-exact, shown as a diff.
# Also what other tools read of the board's settings (GET_GAINS, GET_CONFIG): the log's header uses it.
#
# The wire and the board's settings file carry each gain as an integer x 10^4 (slave/store.py), so the integers
# are what is compared: "bit-exact" means the same three integers per side came back.
import json
import os
import sys
import tempfile

from common import messages as M
from ddr import models, protocol, wire_text
from ddr.errors import DdrError
from ddr.link import LinkError
from slave import config as slave_config
from slave.store import gains_from_e4, gains_to_e4

SIDES = ("l", "r")
KEYS = models.GAIN_KEYS  # kp (duty per rad/s), ki (duty per rad), awc_gain (1/s)
E4_KEYS = ("kp_e4", "ki_e4", "awc_e4")
VERSION = 1  # tune's gains file version
ESTIMATORS = wire_text.ESTIMATORS  # CONFIG.estimator 0, 1
AWC_NAMES = wire_text.AWC_MODES  # CONFIG.awc 0, 1, 2
BUSY_MODES = (M.ARMED, M.BENCH)  # the slave answers GET_GAINS / GET_CONFIG only outside these (slave/node.py)


mode_name = wire_text.mode_name


def board_mode(link, timeout_s=0.5):
    """The slave's mode from its latest TELEMETRY or HEARTBEAT (waiting up to timeout_s for one), or None."""
    msg = link.wait_for(lambda m: m.msg_id in (M.TELEMETRY, M.HEARTBEAT), timeout_s, past=True)
    if msg is None:
        return None
    return msg.values[9] if msg.msg_id == M.TELEMETRY else msg.values[1]


def _ask(link, msg_id, values, reply_id, what):
    try:
        return link.request(msg_id, values, reply_id=reply_id)
    except LinkError:
        mode = board_mode(link, 0.0)
        if mode in BUSY_MODES:
            raise DdrError("cannot read the %s: the slave answers only while DISARMED and it is %s (disarm it first)"
                           % (what, mode_name(mode))) from None
        if mode is None:
            raise DdrError("no reply from the slave to %s and no telemetry either: is it connected, powered and at "
                           "115200 baud?" % protocol.name(msg_id)) from None
        raise


def read_gains(link):
    """{"l": [kp_e4, ki_e4, awc_e4], "r": [...]}: the integers the slave stores."""
    out = {}
    for i, side in enumerate(SIDES):
        out[side] = list(_ask(link, M.GET_GAINS, (i,), M.GAINS, "gains").values[1:])
    return out


def read_config(link):
    """CONFIG's fields by name (decode, estimator, ma_window, loop_hz, awc, pll_bw_dr_s, duty_limit, deadzone)."""
    return _ask(link, M.GET_CONFIG, (0,), M.CONFIG, "configuration").fields()


def describe_config(cfg):
    est = cfg["estimator"]
    awc = cfg["awc"]
    return ("decode x%d, estimator %s, ma_window %d ticks, loop %d Hz, awc %s, pll_bandwidth %g rad/s, duty_limit %d, "
            "deadzone_comp %d duty" % (cfg["decode"], ESTIMATORS[est] if est < 2 else est, cfg["ma_window"],
                                       cfg["loop_hz"], AWC_NAMES[awc] if awc < 3 else awc, cfg["pll_bw_dr_s"] / 10.0,
                                       cfg["duty_limit"], cfg["deadzone"]))


def e4_text(v):
    """An x 10^4 integer as its exact decimal (450000 -> 45, 521234 -> 52.1234): no float in between."""
    whole, frac = divmod(v, 10000)
    return ("%d.%04d" % (whole, frac)).rstrip("0").rstrip(".")


def describe_gains(e4):
    return "kp %s duty per rad/s, ki %s duty per rad, awc_gain %s /s (x 10^4: %d %d %d)" % (
        e4_text(e4[0]), e4_text(e4[1]), e4_text(e4[2]), e4[0], e4[1], e4[2])


# the file ----------------------------------------------------------------------------------------------------------

def load_file(path, estimator=slave_config.DEFAULTS["estimator"], loop_hz=slave_config.DEFAULTS["loop_hz"]):
    """{"l": e4, "r": e4} from a gains file as `ddr tune` writes it, checked as the firmware checks SET_GAINS
    (with the firmware's default estimator and loop rate; check() again with the board's). DdrError if bad."""
    floats = models.load_gains(path)  # shape, numbers, range (and one-line errors for unreadable files)
    with open(path) as f:
        doc = json.load(f)
    if "version" in doc and doc["version"] != VERSION:
        raise DdrError("gains file %s: version %r, this ddr reads version %d" % (path, doc["version"], VERSION))
    out = {}
    for side in SIDES:
        e4 = gains_to_e4(floats["gains_" + side])  # the firmware's own conversion
        given = doc[side]
        for k, key, v in zip(KEYS, E4_KEYS, e4):
            if key in given and (isinstance(given[key], bool) or given[key] != v):
                raise DdrError("gains file %s: side %s: %s %r and %s %r disagree (%s must be round(%s x 10^4) = %d)"
                               % (path, side, k, given[k], key, given[key], key, k, v))
        out[side] = e4
    check(out, estimator, loop_hz, "gains file %s" % path, "the default")
    return out


def check(gains, estimator, loop_hz, what, whose="its"):
    """The firmware's rule for SET_GAINS (slave.config.check_gains on the integers it would store)."""
    for side in SIDES:
        try:
            slave_config.check_gains("gains_" + side, gains_from_e4(gains[side]), estimator, loop_hz)
        except ValueError as exc:
            raise DdrError("%s: %s (the slave refuses it with %s %s estimator at %d Hz; docs/anti-windup.md)" % (
                what, exc, whose, estimator, loop_hz)) from None


def document(gains, source):
    """The gains file `ddr tune` writes, with what the board holds (no design section: the board does not know it)."""
    doc = {"version": VERSION, "source": source}
    for side in SIDES:
        e4 = gains[side]
        g = gains_from_e4(e4)
        doc[side] = {k: g[k] for k in KEYS}
        doc[side].update(zip(E4_KEYS, e4))
    return doc


def check_output(path):
    """Refuse an output path that cannot be written, before the board is asked anything."""
    if path == "-":
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise DdrError("cannot write %s: no folder %s" % (path, folder))
    if os.path.isdir(path):
        raise DdrError("cannot write %s: it is a folder" % path)


def write_file(path, doc):
    """JSON to path atomically (a temporary file beside it, then os.replace), or to stdout for '-'."""
    text = json.dumps(doc, indent=2, sort_keys=True) + "\n"
    if path == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    folder = os.path.dirname(os.path.abspath(path))
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise DdrError("cannot write %s: %s" % (path, exc.strerror)) from None
    finally:
        if tmp is not None:
            try:
                os.remove(tmp)
            except OSError:
                pass


# the board ---------------------------------------------------------------------------------------------------------

def diff_lines(before, after):
    lines = []
    for side in SIDES:
        for k, a, b in zip(KEYS, before[side], after[side]):
            change = "%s -> %s" % (e4_text(a), e4_text(b)) if a != b else "%s (unchanged)" % e4_text(a)
            lines.append("  %s %-8s %s" % (side, k, change))
    return lines


def push(link, gains, port):
    """SET_GAINS per side, read back; returns (before, after). DdrError if refused or not read back bit-exact."""
    mode = board_mode(link, 0.5)
    if mode is not None and mode != M.DISARMED:
        raise DdrError("the slave is %s: it takes gains only while DISARMED (nothing sent)" % mode_name(mode))
    cfg = read_config(link)
    est = cfg["estimator"]
    check(gains, ESTIMATORS[est] if est < 2 else "?", cfg["loop_hz"], "the gains for %s" % port)
    before = read_gains(link)
    done = []
    try:
        for i, side in enumerate(SIDES):
            link.request(M.SET_GAINS, (i,) + tuple(gains[side]))
            done.append(side)
    except LinkError as exc:
        note = ""
        if done:  # put back what was changed, so the board is not left half updated
            try:
                for side in done:
                    link.request(M.SET_GAINS, (SIDES.index(side),) + tuple(before[side]))
                note = "; side %s put back as it was" % ",".join(done)
            except LinkError:
                note = "; side %s was changed and could not be put back" % ",".join(done)
        raise DdrError("%s%s" % (exc, note)) from None
    after = read_gains(link)
    if after != gains:
        raise DdrError("the slave's gains read back differ from what was sent: sent %s, read %s" % (gains, after))
    return before, after


def pull(link):
    return read_gains(link)


def main(action, port, path, link=None):
    """`ddr gains push|pull`; every check that needs no board is done before the port is opened."""
    from ddr.link import SerialLink

    if action == "push":
        if path is None or path == "-":
            raise DdrError("gains push needs the gains FILE (as ddr tune --out writes it)")
        gains = load_file(path)
    else:
        path = path or "-"
        check_output(path)
    own = link is None
    if own:
        link = SerialLink(port)
    try:
        if action == "push":
            before, after = push(link, gains, port)
            print("pushed %s to %s, read back bit-exact:" % (path, port))
            print("\n".join(diff_lines(before, after)))
            return 0
        got = pull(link)
        write_file(path, document(got, "ddr gains pull --port %s" % port))
        report = sys.stderr if path == "-" else sys.stdout
        for side in SIDES:
            print("%s: %s" % (side, describe_gains(got[side])), file=report)
        if path != "-":
            print("wrote " + path, file=report)
        return 0
    finally:
        if own:
            link.close()
