# The console's commands for the master over its host link (ddr.link.RobotLink): the robot's modes, its goals (goto,
# a waypoint file, circle, lemniscate, zig-zag) and the wait for their end, the stream, the slave's gains and
# configuration relayed; modes and faults by name, x/y in m, headings in degrees, wheel speeds in rad/s.
import math
import time

from common import host_messages as H
from common import messages as M
from ddr import console_slave as slave
from ddr import protocol, telemetry_view, waypoints, wire_text
from ddr.console import Command, CommandTable, ConsoleError, number
from ddr.link import KEY_ENV, PATH_KINDS, LinkError, RobotLink

BOOT, IDLE, ARMED, RUNNING, FAULT, ESTOP = range(6)  # protocol.MASTER_MODES' order (master/node.py)
STREAM_HZ = 5  # POSE rate asked for when a command needs it and no stream is on
WATCH_HZ = 10  # watch's rate (it refreshes every 0.1 s)
STEP_S = 0.05  # how often waits look again (through session.sleep, so a stepped simulator advances)
MODE_S = 3.0  # arm, disarm, clear, config set: how long the mode may take to follow (clear goes through BOOT)
FRESH_MODE_S = 0.6  # a refusal's mode: the master's next HEARTBEAT (every 0.5 s) or POSE within this
START_S = 3.0  # wait: how long a goal may take to show RUNNING
GOAL_S = 600.0  # wait: how long a goal may run
PROBE_S = 1.5  # how long a socket:// port has to answer with HELLO to be taken for the master
_CONTROL = {0: "nobody controls", 1: "we control", 2: "another client controls"}


def mode_name(v):
    return protocol.MASTER_MODES[v] if 0 <= v < len(protocol.MASTER_MODES) else "%d?" % v


def fault_name(v):
    return protocol.MASTER_FAULTS[v] if 0 <= v < len(protocol.MASTER_FAULTS) else "%d?" % v


def probe(url, key=None):
    """A RobotLink when url answers with the master's HELLO within PROBE_S, else None (another board, or
    nothing)."""
    try:
        return RobotLink(url, key=key, hello_timeout_s=PROBE_S)
    except LinkError as exc:
        if "no HELLO" in str(exc):
            return None
        raise


def open_link(key=None, first=None, **kw):
    """A link factory for console.Session: RobotLink(url, key); `first` (probe's link) serves the first call."""
    spare = [first] if first is not None else []

    def factory(url):
        if spare and spare[0].url == url:
            return spare.pop()
        return RobotLink(url, key=key, **kw)
    return factory


# waiting on telemetry ------------------------------------------------------------------------------------------

def _unsigned(link, fn, *args):
    """A read or a stream, sent unsigned: a signed frame of any kind takes control of an uncontrolled robot
    (master/host_link.py), and a console that only looks must not. (A heartbeat the link's thread sends meanwhile
    goes unsigned too: one refresh of control missed, of the 2.5 in the master's 500 ms.)"""
    saved = link.sign
    link.sign = False
    try:
        return fn(*args)
    finally:
        link.sign = saved


def _stream(s, hz):
    """Ask for POSE at hz at least (the console remembers what it asked on this link)."""
    link = s.require_link()
    if getattr(link, "_console_hz", 0) < hz:
        _unsigned(link, link.stream, hz)
        setattr(link, "_console_hz", hz)


def _next(s, pred, timeout_s, seen=None):
    """The first message from now on (or after `seen`) that satisfies pred, looking every STEP_S of s.sleep, or
    None after timeout_s."""
    link = s.require_link()
    seen = link.received if seen is None else seen
    waited = 0.0
    while True:
        msg = link.wait_for(pred, 0.02, seen=seen)
        if msg is not None or waited >= timeout_s or link.error:
            return msg
        s.sleep(STEP_S)
        waited += STEP_S


def _is_pose(m):
    return m.msg_id == H.POSE


def _pose(s):
    """A fresh POSE as a dict (streaming if nothing is)."""
    _stream(s, STREAM_HZ)
    link = s.require_link()
    msg = _next(s, _is_pose, 1.0) or link.latest.get(H.POSE)
    if msg is None:
        raise ConsoleError("no POSE from the master (ddr monitor shows what arrives)")
    return msg.fields()


def _mode_of(m):
    if m.msg_id == H.POSE:
        return m.values[10]
    return m.values[1] if m.msg_id == M.HEARTBEAT else None


def _known_mode(s):
    msgs = [m for m in (s.latest(H.POSE), s.latest(M.HEARTBEAT)) if m is not None]
    return _mode_of(max(msgs, key=lambda m: m.t_rx)) if msgs else None


def _settle(s, want, asked):
    """Say the mode once it is `want` (POSE or HEARTBEAT); a ConsoleError if it is not within MODE_S."""
    _stream(s, STREAM_HZ)
    if _next(s, lambda m: _mode_of(m) == want, MODE_S) is None:
        mode = _known_mode(s)
        raise ConsoleError("%s: OK, but the robot is %s, not %s" % (
            asked, "silent" if mode is None else mode_name(mode), mode_name(want)))
    s.say("mode " + mode_name(want))


def _keyed(s, what):
    """The link, if it can sign: else one line saying the key is needed."""
    link = s.require_link()
    if link.pad is None:
        raise ConsoleError("%s needs the link key: this console's link is read-only (pass --key-file, or set %s; "
                           "ddr provision writes it)" % (what, KEY_ENV))
    return link


def _refused(s, exc):
    """A refusal says the robot's mode too: from a POSE or HEARTBEAT received after it (the newest one from before
    may predate an ESTOP the refusal already saw), or "mode unknown"."""
    link = s.link
    if "refused" not in str(exc) or link is None:
        return exc
    msg = None if link.error else _next(s, lambda m: _mode_of(m) is not None, FRESH_MODE_S, seen=link.received)
    return LinkError("%s (%s)" % (exc, "mode unknown" if msg is None else "the robot is " + mode_name(_mode_of(msg))))


def _signed(s, what, fn, *args, **kw):
    link = _keyed(s, what)
    try:
        answer = fn(*args, **kw)
    except LinkError as exc:
        raise _refused(s, exc) from None
    setattr(link, "_console_cmd_t", time.monotonic())  # accepted: ours until a newer HOST_STATS says otherwise
    return answer


# modes and stops -------------------------------------------------------------------------------------------------

def _arm(s, args):
    _signed(s, "arm", s.require_link().arm)
    _settle(s, ARMED, "arm")


def _disarm(s, args):
    _signed(s, "disarm", s.require_link().disarm)
    _settle(s, IDLE, "disarm")


def _clear(s, args):
    _signed(s, "clear", s.require_link().clear)
    _settle(s, IDLE, "clear")


def _stop(s, args):
    s.require_link().stop()
    s.say("STOP: goal dropped, holding zero speed")


def _estop(s, args):
    s.require_link().estop()
    s.say("mode ESTOP (latched: clear releases it)")


# goals -------------------------------------------------------------------------------------------------------------

def _goal(s, what, fn, *args, **kw):
    link = _keyed(s, what)
    seen = link.received
    _signed(s, what, fn, *args, **kw)
    setattr(link, "_console_goal", seen)  # wait follows the goal from here


def _goto(s, args):
    if len(args) not in (2, 3):
        raise ConsoleError("usage: goto X Y [HEADING_DEG]")
    x = number(args[0], "goto X, m", -1e6, 1e6)
    y = number(args[1], "goto Y, m", -1e6, 1e6)
    heading = number(args[2], "goto HEADING_DEG", -360, 360) if len(args) == 3 else None
    _goal(s, "goto", s.require_link().goto, x, y, None if heading is None else math.radians(heading))
    s.say("GOTO x %g m y %g m%s: OK (wait follows it to its end)" % (
        x, y, "" if heading is None else " heading %g deg" % heading))


def _path(s, args):
    if len(args) not in (1, 2) or (len(args) == 2 and args[1] not in PATH_KINDS):
        raise ConsoleError("usage: path FILE [%s]" % "|".join(PATH_KINDS))
    kind = args[1] if len(args) == 2 else "path"
    _keyed(s, "path")
    xy, _ = waypoints.load_waypoints(args[0])
    points = [(float(x), float(y)) for x, y in xy]
    _goal(s, "path", s.require_link().follow, points, kind)
    s.say("PATH %d points (%s) checked and started: OK (wait follows it to its end)" % (len(points), kind))


def _curve(s, args, kind, usage, size_what):
    pos = [a for a in args if a != "--stop-corners"]
    if kind != "zigzag" and len(pos) != len(args):
        raise ConsoleError("usage: " + usage)
    if not 1 <= len(pos) <= (3 if kind == "zigzag" else 2):
        raise ConsoleError("usage: " + usage)
    size = number(pos[0], size_what, 0.001, 65.535)
    legs = int(number(pos[1], "laps" if kind != "zigzag" else "legs", 1, 255)) if len(pos) > 1 else (
        4 if kind == "zigzag" else 1)
    corner = int(number(pos[2], "CORNER_DEG", 0, 255)) if len(pos) > 2 else 90
    rounded = "--stop-corners" not in args
    _goal(s, kind, s.require_link().curve, kind, size, legs=legs, corner_deg=corner, rounded=rounded)
    what = {"circle": "radius %g m, %d lap%s" % (size, legs, "" if legs == 1 else "s"),
            "lemniscate": "a %g m, %d lap%s" % (size, legs, "" if legs == 1 else "s"),
            "zigzag": "leg %g m, %d legs, corners %d deg%s" % (size, legs, corner,
                                                               "" if rounded else ", stopping at each")}[kind]
    s.say("CURVE %s %s: OK (wait follows it to its end)" % (kind, what))


def _circle(s, args):
    _curve(s, args, "circle", "circle R [LAPS]", "circle R, m")


def _lemniscate(s, args):
    _curve(s, args, "lemniscate", "lemniscate A [LAPS]", "lemniscate A, m")


def _zigzag(s, args):
    _curve(s, args, "zigzag", "zigzag LEG [LEGS] [CORNER_DEG] [--stop-corners]", "zigzag LEG, m")


def _wait(s, args):
    if args:
        if len(args) != 1:
            raise ConsoleError("usage: wait [SECONDS]")
        s.sleep(number(args[0], "wait SECONDS", 0.0, 3600.0))
        return
    link = s.require_link()
    seen = getattr(link, "_console_goal", None)
    if seen is None:
        if _known_mode(s) != RUNNING:
            raise ConsoleError("wait: no goal from this console to wait for (goto, path, circle, lemniscate, zigzag)")
        seen = link.received
    _stream(s, STREAM_HZ)
    started = []  # the master's clock (ms) at the first POSE RUNNING (waits look at the messages again each time)

    def ended(m):
        if m.msg_id != H.POSE:
            return False
        if m.values[10] == RUNNING:
            started[:] = started or [m.values[0], m.values[14]]  # its clock, and the goals reached so far
            return False
        return bool(started) and m.values[0] > started[0]

    end = _next(s, ended, START_S, seen=seen)
    if end is None and not started:
        mode = _known_mode(s)
        raise ConsoleError("the robot never started the goal within %g s (it is %s)" % (
            START_S, "silent" if mode is None else mode_name(mode)))
    end = end or _next(s, ended, GOAL_S, seen=seen)
    if end is None:
        raise ConsoleError("the goal did not end within %g s" % GOAL_S)
    setattr(link, "_console_goal", None)
    f = end.fields()
    if f["mode"] != ARMED:
        raise ConsoleError("the goal ended in %s (%s)" % (mode_name(f["mode"]), fault_name(f["fault"])))
    if f["goals_done"] == started[1]:  # the count goes up only when a goal is reached
        raise ConsoleError("the goal was stopped before its end: ARMED at %s" % _where(f))
    s.say("goal reached: ARMED at %s" % _where(f))


def _stream_cmd(s, args):
    link = s.require_link()
    hz = int(number(args[0] if len(args) == 1 else None, "stream HZ", 0, link.max_rate_hz or 20))
    _unsigned(link, link.stream, hz)
    setattr(link, "_console_hz", hz)
    s.say("POSE at %d Hz, HOST_STATS once a second" % hz if hz else "stream off")


# what the robot reports -----------------------------------------------------------------------------------------

def _heading_deg(f):
    return math.degrees(math.remainder(f["theta_mrad"] / 1000.0, 2 * math.pi))


def _where(f):
    return "x %.3f m y %.3f m heading %.1f deg" % (f["x_mm"] / 1000.0, f["y_mm"] / 1000.0, _heading_deg(f))


def _goal_text(f):
    return "goal leg %d of %d" % (f["leg"] + 1, f["legs"]) if f["legs"] else "no goal"  # (POSE counts from 0)


def _stats(s, wait_s):
    """The newest HOST_STATS, waiting for one (it comes once a second to a streaming client) if none has come."""
    link = s.require_link()
    if link.latest.get(H.HOST_STATS) is None:
        _next(s, lambda m: m.msg_id == H.HOST_STATS, wait_s)
    msg = link.latest.get(H.HOST_STATS)
    return msg.fields() if msg is not None else None


def _control(link):
    """Who controls the robot: the newest HOST_STATS, unless a command of ours was accepted since."""
    st = link.latest.get(H.HOST_STATS)
    t_cmd = getattr(link, "_console_cmd_t", None)
    if t_cmd is not None and (st is None or st.t_rx < t_cmd):
        return _CONTROL[1]
    return _CONTROL.get(st.values[9], "?") if st is not None else "control unknown"


def _host_rx(link):
    st = link.stats()
    return "this host received %d, bad %d, gaps %d" % (
        st["received"], sum(v for k, v in st.items() if k not in ("received", "seq_gap")), st["seq_gap"])


def _status(s, args):
    f = _pose(s)
    st = _stats(s, 1.2)
    s.say("mode %s fault %s | %s | %s | master clock %.2f s" % (
        mode_name(f["mode"]), fault_name(f["fault"]), _goal_text(f), _control(s.require_link()), f["t_ms"] / 1000.0))
    s.say("pose " + _where(f))
    for side, k in (("left ", "l"), ("right", "r")):
        s.say("%s setpoint %7.2f rad/s  speed %7.2f rad/s  duty %5d" % (
            side, f["sp_%s_crad_s" % k] / 100.0, f["w_%s_crad_s" % k] / 100.0, f["duty_" + k]))
    if st is None:
        s.say("links: no HOST_STATS yet (it comes once a second while streaming) | " + _host_rx(s.require_link()))
        return
    s.say("slave link: lost %d rejected %d reboots %d" % (st["slave_lost"], st["slave_rejected"], st["slave_reboots"]))
    s.say("host link: accepted %d bad_mac %d stale %d no_auth %d dropped %d | clients %d | %s" % (
        st["host_frames"], st["bad_mac"], st["stale"], st["no_auth"], st["tx_dropped"], st["clients"],
        _host_rx(s.require_link())))


def status_line(link):
    """The status bar, and a `watch` line off a terminal."""
    msg = link.latest.get(H.POSE)
    if msg is None:
        return "no POSE yet (stream HZ)"
    f = msg.fields()
    control = _control(link)
    return "%s %s| %s | %s | sp %.2f %.2f w %.2f %.2f rad/s | duty %d %d | %s%s" % (
        mode_name(f["mode"]), "" if f["fault"] == 0 else "(%s) " % fault_name(f["fault"]), _goal_text(f),
        _where(f), f["sp_l_crad_s"] / 100.0, f["sp_r_crad_s"] / 100.0, f["w_l_crad_s"] / 100.0,
        f["w_r_crad_s"] / 100.0, f["duty_l"], f["duty_r"], control, "" if link.pad is not None else " (read-only)")


def _view(link):
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    msg = link.latest.get(H.POSE)
    if msg is None:
        return Text("no POSE yet")
    f = msg.fields()
    wheels = Table(show_header=True, header_style="bold")
    for col in ("wheel", "setpoint, rad/s", "speed, rad/s", "duty (of 1023)"):
        wheels.add_column(col, justify="left" if col == "wheel" else "right")
    for side, k in (("left", "l"), ("right", "r")):
        wheels.add_row(side, "%.2f" % (f["sp_%s_crad_s" % k] / 100.0), "%.2f" % (f["w_%s_crad_s" % k] / 100.0),
                       str(f["duty_" + k]))
    parts = [Text("mode %s   fault %s   %s   master clock %.2f s" % (
        mode_name(f["mode"]), fault_name(f["fault"]), _goal_text(f), f["t_ms"] / 1000.0), style="bold"),
        Text("pose " + _where(f)), wheels]
    st = link.latest.get(H.HOST_STATS)
    if st is not None:
        v = st.fields()
        parts.append(Text("slave link: lost %d rejected %d reboots %d" % (v["slave_lost"], v["slave_rejected"],
                                                                            v["slave_reboots"])))
        parts.append(Text("host link: accepted %d bad_mac %d stale %d no_auth %d | clients %d | %s" % (
            v["host_frames"], v["bad_mac"], v["stale"], v["no_auth"], v["clients"], _control(link))))
    parts.append(Text(_host_rx(link)))
    return Group(*parts)


def _watch(s, args):
    terminal = s.out.isatty()
    seconds = number(args[0], "watch SECONDS", 0, 86400) if args else (0.0 if terminal else 1.0)
    if not terminal and seconds <= 0:
        raise ConsoleError("watch SECONDS: off a terminal it needs a duration")
    _stream(s, WATCH_HZ)
    link = s.require_link()
    telemetry_view.live(s, seconds, terminal, H.POSE, WATCH_HZ, 0.2,
                        lambda last: ("t %.2f s " % (last.values[0] / 1000.0) if last is not None else "")
                        + status_line(link), lambda: _view(link))


# the slave's gains and configuration, relayed (the slave answers only while the robot is IDLE) ---------------------

def _read_gains(s, side):
    try:
        link = s.require_link()
        return _unsigned(link, link.get_gains, side).values[1:]
    except LinkError as exc:
        raise _refused(s, exc) from None


def _gains(s, args):
    if args and args[0] == "set":
        if len(args) != 5:
            raise ConsoleError("usage: gains set l|r|both KP KI AWC_GAIN")
        side = slave._side(args[1])
        e4 = tuple(slave._gain_e4(t, n) for t, n in zip(args[2:], slave.GAIN_NAMES))
        _signed(s, "gains set", s.require_link().set_gains, (side,) + e4)
        s.say("SET_GAINS %s: OK" % wire_text.SIDES[side])
        for k in ((0, 1) if side == 2 else (side,)):
            back = _read_gains(s, k)
            if tuple(back) != e4:
                raise ConsoleError("gains %s read back as %s, not %s" % (wire_text.SIDES[k], back, e4))
            s.say(slave._gains_text(k, back) + " read back bit-exact")
        return
    if len(args) > 1:
        raise ConsoleError("usage: gains [l|r|both] | gains set l|r|both KP KI AWC_GAIN")
    side = slave._side(args[0]) if args else 2
    for k in ((0, 1) if side == 2 else (side,)):
        s.say(slave._gains_text(k, _read_gains(s, k)))


def _read_config(s):
    try:
        link = s.require_link()
        return dict(zip(slave.CONFIG_NAMES, _unsigned(link, link.get_config).values))
    except LinkError as exc:
        raise _refused(s, exc) from None


def _config(s, args):
    if not args:
        s.say(slave._config_text(_read_config(s)))
        return
    if args[0] != "set" or len(args) < 2:
        raise ConsoleError("usage: config | config set NAME=VALUE ... (names: %s)" % ", ".join(slave.CONFIG_NAMES))
    changes = {}
    for a in args[1:]:
        name, eq, text = a.partition("=")
        if not eq or name not in slave.CONFIG_NAMES:
            raise ConsoleError("config set: NAME=VALUE with NAME one of %s, got %r" % (
                ", ".join(slave.CONFIG_NAMES), a))
        changes[name] = slave._config_value(name, text)
    _keyed(s, "config set")
    c = _read_config(s)
    c.update(changes)
    _signed(s, "config set", s.require_link().set_config, tuple(c[n] for n in slave.CONFIG_NAMES))
    s.say("SET_CONFIG: OK (the master checks the slave again: BOOT, then IDLE)")
    _settle(s, IDLE, "config set")
    back = _read_config(s)
    if back != c:
        raise ConsoleError("config read back differs: " + slave._config_text(back))
    s.say(slave._config_text(back))


# the session's start and end ---------------------------------------------------------------------------------------

def _on_start(s):
    link = s.require_link()
    if link.pad is None:
        s.say("read-only link: no link key (--key-file, $%s or ~/.config/ddr/robot.key); status, watch, stop and "
              "estop work" % KEY_ENV)
    elif not link.robot_has_key:
        s.say("read-only link: the robot has no link key (ddr provision writes it); status, watch, stop and estop "
              "work")
    try:
        _stream(s, STREAM_HZ)  # the status bar's POSE
    except LinkError as exc:
        s.say("error: %s" % exc)


def _on_exit(s):
    link = s.require_link()
    if link.controlling and _known_mode(s) in (ARMED, RUNNING):
        _disarm(s, [])


_KEY = "\nNeeds the link key (signed)."
TABLE = CommandTable("master", [
    Command("status", _status, "", "mode, fault, goal, pose, wheels and both links (newest POSE and HOST_STATS)"),
    Command("watch", _watch, "[SECONDS]", "live pose and wheels, refreshed in place (Ctrl-C ends it)",
            "Off a terminal: a line every 0.1 s for SECONDS (default 1). Streams POSE at 10 Hz."),
    Command("arm", _arm, "", "SET_MODE ARMED: the slave's wheel loops on, holding zero", _KEY.strip()),
    Command("disarm", _disarm, "", "SET_MODE DISARMED: motors off (IDLE)", _KEY.strip()),
    Command("clear", _clear, "", "release an ESTOP or a fault: back through BOOT to IDLE", _KEY.strip()),
    Command("stop", _stop, "", "STOP: drop the goal, hold zero speed (ARMED); works without the key"),
    Command("estop", _estop, "", "ESTOP: motors off at once, latched until clear; works without the key"),
    Command("goto", _goto, "X Y [HEADING_DEG]", "drive to (X, Y) m, then turn to the heading if given (ARMED)",
            "Heading in degrees, counter-clockwise from +x." + _KEY),
    Command("path", _path, "FILE [%s]" % "|".join(PATH_KINDS), "follow a waypoint CSV (x_m,y_m[,v_m_s]) (ARMED)",
            "points: stop at each; points-pass: pass through them; path: straight legs, stopping at corners\n"
            "(the default); path-round: rounded corners. 1 to 100 points, checked (count, CRC) before the robot\n"
            "moves." + _KEY, complete=lambda s, args: list(PATH_KINDS) if len(args) == 1 else []),
    Command("circle", _circle, "R [LAPS]", "drive a circle of radius R m from here (ARMED)", _KEY.strip()),
    Command("lemniscate", _lemniscate, "A [LAPS]", "drive a figure eight of half-width A m (ARMED)", _KEY.strip()),
    Command("zigzag", _zigzag, "LEG [LEGS] [CORNER_DEG] [--stop-corners]",
            "a zig-zag of LEGS legs of LEG m (default 4 legs, 90 deg corners, rounded) (ARMED)",
            "--stop-corners: stop and turn at each corner instead of rounding it." + _KEY),
    Command("wait", _wait, "[SECONDS]", "wait for the goal to end (or pause SECONDS)",
            "Without SECONDS: until the last goal this console gave ends, saying where the robot stopped; an\n"
            "error if it ends in FAULT or ESTOP, or another client stopped it. With SECONDS: a pause in a script."),
    Command("stream", _stream_cmd, "HZ", "POSE at HZ (0 off; all clients together at most 20 Hz)",
            "status, watch and wait ask for 5 or 10 Hz themselves when less is streaming."),
    Command("gains", _gains, "[l|r|both] | set l|r|both KP KI AWC_GAIN",
            "the slave's PI and AWC gains, relayed; set them (IDLE) and read them back bit-exact",
            "KP duty per rad/s, KI duty per rad, AWC_GAIN 1/s; at most 4 decimals. Setting needs the link key.",
            complete=slave._complete_gains),
    Command("config", _config, "| set NAME=VALUE ...", "the slave's loop configuration, relayed; change fields (IDLE)",
            "\n".join("%-10s %s" % f for f in slave.CONFIG_FIELDS) + "\nSetting needs the link key; the master then"
            " checks the slave again (BOOT, then IDLE).", complete=slave._complete_config),
], status=lambda s: status_line(s.require_link()), on_exit=_on_exit, on_start=_on_start)
