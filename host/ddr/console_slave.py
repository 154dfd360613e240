# The console's commands for the slave: one per message the host sends it (SET_MODE, SET_SPEED, SET_DUTY,
# SET_GAINS/GET_GAINS, SET_CONFIG/GET_CONFIG, ESTOP, HEARTBEAT), with units and names as people read them.
from decimal import Decimal, InvalidOperation

from common import messages as M
from ddr import telemetry_view, wire_text
from ddr.console import Command, CommandTable, ConsoleError, number
from ddr.link import LinkError
from slave import config as slave_config
from slave.store import gains_from_e4

SPEED_MAX_RAD_S = 100.0  # what SET_SPEED may carry (the slave clamps to its rated top speed)
TTL_MAX_MS = 300  # the slave holds a command at most this long (docs/protocol.md)
REPEAT_S = 0.1  # --for: how often the command is sent again (well inside its ttl)
GAIN_LIMIT_E4 = 1 << 30  # each gain times 10^4: 0 <= v < 2^30 on the wire
GAIN_NAMES = ("kp", "ki", "awc_gain")
# SET_CONFIG's fields in wire order: (name people type, how to read it, how to show it)
CONFIG_FIELDS = (
    ("decode", "1, 2 or 4 (x1, x2, x4 quadrature decoding)"),
    ("estimator", "ma or pll"),
    ("ma_window", "moving-average window, ticks"),
    ("loop_hz", "velocity-loop rate, Hz"),
    ("awc", "none, clamp or static"),
    ("pll_bw", "tracking-loop bandwidth, rad/s (0.1 resolution)"),
    ("duty_limit", "largest duty, of 1023"),
    ("deadzone", "dead-zone compensation, duty"),
)
CONFIG_NAMES = tuple(n for n, _ in CONFIG_FIELDS)
_ENUM_VALUES = {"decode": ("1", "2", "4"), "estimator": wire_text.ESTIMATORS, "awc": wire_text.AWC_MODES}


def _in_mode(s):
    mode = s.known_mode()
    return "" if mode is None else " (the slave is %s)" % wire_text.mode_name(mode)


def _request(s, msg_id, values, once=False):
    """An acknowledged request; a refusal says the slave's mode too. once: a single try (SET_SPEED, SET_DUTY:
    a newer command supersedes a lost one)."""
    link = s.require_link()
    saved = link.retries
    if once:
        link.retries = 0
    try:
        return link.request(msg_id, values)
    except LinkError as exc:
        if "refused" in str(exc):
            raise LinkError(str(exc) + _in_mode(s)) from None
        raise
    finally:
        link.retries = saved


def _set_mode(s, mode, clear=0):
    _request(s, M.SET_MODE, (mode, clear))
    s.say("mode %s" % wire_text.mode_name(mode))


def _no_reply_while_moving(s, what):
    """GET_GAINS and GET_CONFIG are refused without an answer while the wheels may turn (the reply costs the board
    2-4 ms): say so instead of waiting for a reply that cannot come."""
    if s.known_mode() in (M.ARMED, M.BENCH):
        raise ConsoleError("%s refused: BAD_STATE%s: the slave answers it only when not ARMED or BENCH (disarm first)"
                           % (what, _in_mode(s)))


def _options(args, names):
    """Split '--name value' options (names: {'--ttl': default}) from positional arguments."""
    opts = dict(names)
    pos = []
    it = iter(args)
    for a in it:
        if a in names:
            opts[a] = next(it, None)
            if opts[a] is None:
                raise ConsoleError("%s needs a value" % a)
        elif a.startswith("--") and not a[2:3].isdigit():
            raise ConsoleError("unknown option %s (known: %s)" % (a, ", ".join(sorted(names))))
        else:
            pos.append(a)
    return pos, opts


# modes ---------------------------------------------------------------------------------------------------------

def _arm(s, args):
    _set_mode(s, M.ARMED)


def _disarm(s, args):
    _set_mode(s, M.DISARMED)


def _bench(s, args):
    _set_mode(s, M.BENCH)


def _clear(s, args):
    _set_mode(s, M.DISARMED, clear=1)


def _estop(s, args):
    reason = int(number(args[0], "estop REASON", 0, 255)) if args else 0
    _request(s, M.ESTOP, (reason,))
    s.say("mode ESTOP (latched: clear releases it)")


# motion --------------------------------------------------------------------------------------------------------

def _drive(s, args, msg_id, usage, lo, hi, scale, unit):
    pos, opts = _options(args, {"--ttl": str(TTL_MAX_MS), "--for": "0"})
    if len(pos) != 2:
        raise ConsoleError("usage: " + usage)
    left = number(pos[0], "left, " + unit, lo, hi)
    right = number(pos[1], "right, " + unit, lo, hi)
    ttl = int(number(opts["--ttl"], "--ttl, ms", 1, TTL_MAX_MS))
    hold = number(opts["--for"], "--for, s", 0, 3600)
    values = (int(round(left * scale)), int(round(right * scale)), ttl)
    _request(s, msg_id, values, once=True)
    name = wire_text.message_name(msg_id)
    s.say("%s left %g right %g%s, ttl %d ms: OK" % (name, left, right, " " + unit if scale != 1.0 else "", ttl))
    if hold <= 0:
        return
    link = s.require_link()
    try:
        for _ in range(int(round(hold / REPEAT_S)) - 1):
            s.sleep(REPEAT_S)
            link.send(msg_id, values)
        s.sleep(REPEAT_S)
    except KeyboardInterrupt:  # (Ctrl-C, or SIGTERM): the wheels stop, then the script ends (console.run)
        try:
            _request(s, msg_id, (0, 0, ttl))  # acknowledged, retried: a lost stop would leave the setpoint
            s.say("%s 0 0: stopped early" % name)
        except LinkError as exc:
            s.say("%s 0 0 not acknowledged (%s): the command lapses in %d ms" % (name, exc, ttl))
        raise
    s.say("held %g s; the command lapses in %d ms" % (hold, ttl))


def _speed(s, args):
    _drive(s, args, M.SET_SPEED, "speed LEFT RIGHT [--ttl MS] [--for S]", -SPEED_MAX_RAD_S, SPEED_MAX_RAD_S,
           100.0, "rad/s")


def _stop(s, args):
    _drive(s, ["0", "0"], M.SET_SPEED, "stop", 0, 0, 100.0, "rad/s")


def _duty(s, args):
    if s.known_mode() not in (None, M.BENCH):
        raise ConsoleError("SET_DUTY needs BENCH mode%s: bench first" % _in_mode(s))
    _drive(s, args, M.SET_DUTY, "duty LEFT RIGHT [--ttl MS] [--for S]", -1023, 1023, 1.0, "duty")


# gains and configuration ----------------------------------------------------------------------------------------

def _read_gains(s, side):
    _no_reply_while_moving(s, "GET_GAINS")
    return s.require_link().request(M.GET_GAINS, (side,), reply_id=M.GAINS).values[1:]


def _gains_text(side, e4):
    return "gains %s: %s (e4 %d %d %d)" % (wire_text.SIDES[side], " ".join(
        "%s %s" % (n, Decimal(v).scaleb(-4)) for n, v in zip(GAIN_NAMES, e4)), *e4)


def _gain_e4(text, name):
    """A gain as typed (45.1234) to its exact wire integer (451234): decimal, never through a float."""
    try:
        d = Decimal(text).scaleb(4)
    except InvalidOperation:
        d = Decimal("NaN")
    if not d.is_finite() or d != d.to_integral_value() or not 0 <= d < GAIN_LIMIT_E4:
        raise ConsoleError("%s: a number from 0 to %s with at most 4 decimals, got %r"
                           % (name, Decimal(GAIN_LIMIT_E4 - 1).scaleb(-4), text))
    return int(d)


def _side(text):
    if text not in wire_text.SIDES:
        raise ConsoleError("side: l, r or both, got %r" % text)
    return wire_text.SIDES.index(text)


def _gains(s, args):
    if args and args[0] == "set":
        if len(args) != 5:
            raise ConsoleError("usage: gains set l|r|both KP KI AWC_GAIN")
        side = _side(args[1])
        e4 = tuple(_gain_e4(t, n) for t, n in zip(args[2:], GAIN_NAMES))
        _check_gains(s, side, e4)
        _request(s, M.SET_GAINS, (side,) + e4)
        s.say("SET_GAINS %s: OK" % wire_text.SIDES[side])
        for k in ((0, 1) if side == 2 else (side,)):
            back = _read_gains(s, k)
            if tuple(back) != e4:
                raise ConsoleError("gains %s read back as %s, not %s" % (wire_text.SIDES[k], back, e4))
            s.say(_gains_text(k, back) + " read back bit-exact")
        return
    if len(args) > 1:
        raise ConsoleError("usage: gains [l|r|both] | gains set l|r|both KP KI AWC_GAIN")
    side = _side(args[0]) if args else 2
    for k in ((0, 1) if side == 2 else (side,)):
        s.say(_gains_text(k, _read_gains(s, k)))


def _firmware_rule(what, check):
    """check() is the firmware's own (slave.config): its ValueError becomes one line naming the bound, before
    anything is sent (the slave would only answer BAD_ARG)."""
    try:
        check()
    except ValueError as exc:
        raise ConsoleError("%s: %s (the slave refuses it: nothing was sent; docs/anti-windup.md)" % (what, exc)) \
            from None


def _check_gains(s, side, e4):
    """SET_GAINS by the slave's rule (slave.config.check_gains, as ddr gains checks): with the estimator and loop
    rate the board runs. (Not DISARMED: the slave refuses SET_GAINS with BAD_STATE whatever the gains.)"""
    if s.known_mode() not in (None, M.DISARMED):
        return
    c = _read_config(s)
    estimator, hz = wire_text.ESTIMATORS[c["estimator"]], c["loop_hz"]
    for k in ((0, 1) if side == 2 else (side,)):
        name = "gains_" + "lr"[k]
        _firmware_rule("gains set %s" % wire_text.SIDES[side],
                       lambda: slave_config.check_gains(name, gains_from_e4(e4), estimator, hz))


def _check_config(s, c):
    """SET_CONFIG by the slave's rule: slave.config.merged on what the slave would store (slave/node.py's
    _set_config: the eight fields over its gains)."""
    cfg = {"decode": c["decode"], "estimator": wire_text.ESTIMATORS[c["estimator"]], "ma_window": c["ma_window"],
           "loop_hz": c["loop_hz"], "awc": wire_text.AWC_MODES[c["awc"]], "pll_bandwidth": c["pll_bw"] / 10.0,
           "duty_limit": c["duty_limit"], "deadzone_comp": c["deadzone"]}
    for k in (0, 1):
        cfg["gains_" + "lr"[k]] = gains_from_e4(_read_gains(s, k))
    _firmware_rule("config set", lambda: slave_config.merged(cfg))


def _read_config(s):
    _no_reply_while_moving(s, "GET_CONFIG")
    return dict(zip(CONFIG_NAMES, s.require_link().request(M.GET_CONFIG, (0,), reply_id=M.CONFIG).values))


def _config_text(c):
    shown = dict(c, estimator=wire_text.ESTIMATORS[c["estimator"]] if c["estimator"] < 2 else c["estimator"],
                 awc=wire_text.AWC_MODES[c["awc"]] if c["awc"] < 3 else c["awc"], pll_bw="%.1f rad/s" % (c["pll_bw"] / 10.0))
    return "config: " + " ".join("%s %s" % (n, shown[n]) for n in CONFIG_NAMES)


def _config_value(name, text):
    if name in ("estimator", "awc"):
        choices = _ENUM_VALUES[name]
        if text not in choices:
            raise ConsoleError("%s: %s, got %r" % (name, " or ".join(choices), text))
        return choices.index(text)
    if name == "decode" and text not in _ENUM_VALUES["decode"]:
        raise ConsoleError("decode: 1, 2 or 4, got %r" % text)
    if name == "pll_bw":
        return int(round(number(text, "pll_bw, rad/s", 0, 6553.5) * 10))
    hi = 255 if name in ("decode", "ma_window", "loop_hz") else 65535
    v = number(text, name, 0, hi)
    if v != int(v):
        raise ConsoleError("%s: a whole number, got %r" % (name, text))
    return int(v)


def _config(s, args):
    if not args:
        s.say(_config_text(_read_config(s)))
        return
    if args[0] != "set" or len(args) < 2:
        raise ConsoleError("usage: config | config set NAME=VALUE ... (names: %s)" % ", ".join(CONFIG_NAMES))
    changes = {}
    for a in args[1:]:
        name, eq, text = a.partition("=")
        if not eq or name not in CONFIG_NAMES:
            raise ConsoleError("config set: NAME=VALUE with NAME one of %s, got %r" % (", ".join(CONFIG_NAMES), a))
        changes[name] = _config_value(name, text)
    c = _read_config(s)
    c.update(changes)
    _check_config(s, c)
    _request(s, M.SET_CONFIG, tuple(c[n] for n in CONFIG_NAMES))
    s.say("SET_CONFIG: OK")
    back = _read_config(s)
    if back != c:
        raise ConsoleError("config read back differs: " + _config_text(back))
    s.say(_config_text(back))


# what the slave reports -----------------------------------------------------------------------------------------

def _fresh(s, msg_id, tries=10):
    """The newest msg_id once one more has arrived (waiting in short steps of s.sleep, so a stepped simulator
    advances), or the newest one already received, or None. After the first to arrive the reader is given 50 ms to
    take what is already on its way: a stepped simulator writes a whole step's frames at once, and the first of them
    read is the oldest."""
    link = s.require_link()
    seen = link.received
    for _ in range(tries):
        msg = link.wait_for(lambda m: m.msg_id == msg_id, 0.05, seen=seen)
        if msg is not None:
            link.wait_for(lambda m: False, 0.05)  # (a wait on the reader, not a sleep: nothing matches)
            return link.latest.get(msg_id, msg)
        s.sleep(0.02)
    return link.latest.get(msg_id)


def _status(s, args):
    t = _fresh(s, M.TELEMETRY)
    if t is None:
        raise ConsoleError("no telemetry from the slave (wrong port or baud rate? ddr monitor shows what arrives)")
    f = t.fields()
    hb = s.latest(M.HEARTBEAT)
    extra = ""
    if hb is not None:
        h = hb.fields()
        extra = " | uptime %.1f s last_err %s" % (h["uptime_ms"] / 1000.0, wire_text.error_name(h["last_err"]))
    s.say("mode %s flags %s%s" % (wire_text.mode_name(f["mode"]), wire_text.flag_names(f["flags"]), extra))
    for side, k in (("left ", "l"), ("right", "r")):
        s.say("%s setpoint %7.2f rad/s  speed %7.2f rad/s  duty %5d  counts %d" % (
            side, f["sp_%s_crad_s" % k] / 100.0, f["w_%s_crad_s" % k] / 100.0, f["duty_" + k], f["count_" + k]))


def _stats(s, args):
    ls = s.latest(M.LINK_STATS)
    if ls is None:
        s.say("slave: no LINK_STATS yet (it sends them once a second)")
    else:
        s.say("slave received: " + wire_text.fields_text(M.LINK_STATS, ls.values).replace("=", " "))
    s.say("host received: " + " ".join("%s %d" % kv for kv in s.require_link().stats().items()))
    err = s.latest(M.ERROR)
    if err is not None:
        s.say("last ERROR: " + wire_text.fields_text(M.ERROR, err.values))


def _watch(s, args):
    terminal = s.out.isatty()
    seconds = number(args[0], "watch SECONDS", 0, 86400) if args else (0.0 if terminal else 1.0)
    if not terminal and seconds <= 0:
        raise ConsoleError("watch SECONDS: off a terminal it needs a duration")
    telemetry_view.watch(s, seconds, terminal)


def _heartbeat(s, args):
    s.require_link().send(M.HEARTBEAT, (0, M.DISARMED, 0, 0))
    s.say("HEARTBEAT sent")


def _on_exit(s):
    if s.known_mode() in (M.ARMED, M.BENCH):
        _set_mode(s, M.DISARMED)


def _complete_gains(s, args):
    if not args:
        return ["set"] + list(wire_text.SIDES)
    return list(wire_text.SIDES) if args == ["set"] else []


def _complete_config(s, args):
    if not args:
        return ["set"]
    words = []
    for n in CONFIG_NAMES:
        words += ["%s=%s" % (n, v) for v in _ENUM_VALUES[n]] if n in _ENUM_VALUES else [n + "="]
    return words


_TTL = "--ttl MS (1..300, default 300): how long the slave holds it; --for S: send it again every 0.1 s for S s"
TABLE = CommandTable("slave", [
    Command("status", _status, "", "mode, flags, wheel setpoints, speeds, duties and counts (newest TELEMETRY)"),
    Command("watch", _watch, "[SECONDS]", "live telemetry table, refreshed in place (Ctrl-C ends it)",
            "Off a terminal: a line every 0.1 s for SECONDS (default 1)."),
    Command("arm", _arm, "", "SET_MODE ARMED: wheel loops on at zero speed"),
    Command("disarm", _disarm, "", "SET_MODE DISARMED: motors off"),
    Command("bench", _bench, "", "SET_MODE BENCH: open-loop duty for system identification"),
    Command("speed", _speed, "LEFT RIGHT [--ttl MS] [--for S]", "SET_SPEED, wheel speeds in rad/s (ARMED)",
            _TTL + ".\nThe slave clamps to its rated top speed (40 rad/s) and ramps to zero when the command lapses."),
    Command("stop", _stop, "", "SET_SPEED 0 0"),
    Command("duty", _duty, "LEFT RIGHT [--ttl MS] [--for S]", "SET_DUTY, -1023..1023 (BENCH only)", _TTL + "."),
    Command("gains", _gains, "[l|r|both] | set l|r|both KP KI AWC_GAIN",
            "read the PI and AWC gains, or set them (DISARMED) and read them back bit-exact",
            "KP duty per rad/s, KI duty per rad, AWC_GAIN 1/s; at most 4 decimals (the wire carries gains x 10^4).\n"
            "The slave refuses gains outside its stable region (BAD_ARG).", complete=_complete_gains),
    Command("config", _config, "| set NAME=VALUE ...", "read the loop configuration, or change fields (DISARMED)",
            "\n".join("%-10s %s" % f for f in CONFIG_FIELDS), complete=_complete_config),
    Command("estop", _estop, "[REASON]", "ESTOP: motors off at once, latched in every mode"),
    Command("clear", _clear, "", "SET_MODE DISARMED with clear_estop: release a latched ESTOP"),
    Command("stats", _stats, "", "link statistics from the slave (LINK_STATS) and from this host, last ERROR"),
    Command("heartbeat", _heartbeat, "", "send one HEARTBEAT (the console sends them at 5 Hz by itself)"),
], status=lambda s: telemetry_view.status_line(s.require_link()), on_exit=_on_exit)
