# The slave's live telemetry for people: a one-line status (the console's status bar, plain `watch` lines) and a
# view that rich.live refreshes in place on a terminal.
import time

from common import messages as M
from ddr import wire_text

REFRESH_S = 0.1  # how often the view redraws (TELEMETRY comes at 50 Hz)
STALE_S = 1.0  # telemetry older than this (host clock) is shown as stale


def _tlm(link):
    msg = link.latest.get(M.TELEMETRY)
    return msg.fields() if msg is not None else None


def _age(link, msg_id):
    msg = link.latest.get(msg_id)
    return None if msg is None else time.monotonic() - msg.t_rx


def status_line(link, msg=None):
    """'ARMED flags none | sp 20.00 -20.00 w 19.98 -19.97 rad/s | duty 512 -510 | rx 1204 bad 0 gap 0'."""
    t = msg.fields() if msg is not None else _tlm(link)
    st = link.stats()
    bad = sum(v for k, v in st.items() if k not in ("received", "seq_gap"))
    tail = "rx %d bad %d gap %d" % (st["received"], bad, st["seq_gap"])
    if t is None:
        return "no telemetry yet | " + tail
    stale = " (stale)" if (_age(link, M.TELEMETRY) or 0.0) > STALE_S else ""
    return "%s%s flags %s | sp %.2f %.2f w %.2f %.2f rad/s | duty %d %d | %s" % (
        wire_text.mode_name(t["mode"]), stale, wire_text.flag_names(t["flags"]), t["sp_l_crad_s"] / 100.0,
        t["sp_r_crad_s"] / 100.0, t["w_l_crad_s"] / 100.0, t["w_r_crad_s"] / 100.0, t["duty_l"], t["duty_r"], tail)


def plain_line(link, msg=None):
    """One `watch` line off a terminal: the slave's clock, then the status line (of msg, default the newest)."""
    t = msg.fields() if msg is not None else _tlm(link)
    return ("t %.2f s " % (t["t_ms"] / 1000.0) if t else "") + status_line(link, msg)


def table(link):
    """The newest telemetry, heartbeat and link statistics from both ends, as rich renderables: a line for the
    slave's state, a table of the two wheels, a line per end of the link."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    t = _tlm(link)
    if t is None:
        return Text("no telemetry yet")
    age = _age(link, M.TELEMETRY) or 0.0
    hb = link.latest.get(M.HEARTBEAT)
    state = "mode %s%s   flags %s   saturated %s   slave clock %.2f s" % (
        wire_text.mode_name(t["mode"]), " (stale %.1f s)" % age if age > STALE_S else "",
        wire_text.flag_names(t["flags"]), "yes" if t["flags"] & M.FLAG_SATURATED else "no", t["t_ms"] / 1000.0)
    if hb is not None:
        state += "   last error %s" % wire_text.error_name(hb.values[3])
    wheels = Table(show_header=True, header_style="bold")
    for col in ("wheel", "setpoint, rad/s", "speed, rad/s", "duty (of 1023)", "counts"):
        wheels.add_column(col, justify="left" if col == "wheel" else "right")
    for side, k in (("left", "l"), ("right", "r")):
        wheels.add_row(side, "%.2f" % (t["sp_%s_crad_s" % k] / 100.0), "%.2f" % (t["w_%s_crad_s" % k] / 100.0),
                       str(t["duty_" + k]), str(t["count_" + k]))
    parts = [Text(state, style="bold"), wheels]
    ls = link.latest.get(M.LINK_STATS)
    if ls is not None:
        parts.append(Text("slave received: " + wire_text.fields_text(M.LINK_STATS, ls.values).replace("=", " ")))
    parts.append(Text("host received: " + " ".join("%s %d" % kv for kv in link.stats().items())))
    return Group(*parts)


def watch(session, seconds, out_is_terminal):
    """Show the telemetry for `seconds` (0: until Ctrl-C): a live table on a terminal, else a line per refresh."""
    link = session.require_link()
    live(session, seconds, out_is_terminal, M.TELEMETRY, 1.0 / REFRESH_S, 0.5, lambda last: plain_line(link, last),
         lambda: table(link))


def live(session, seconds, out_is_terminal, msg_id, hz, wait_s, line, view):
    """A view refreshed `hz` times a second for `seconds` (0: until Ctrl-C; the slave's and the master's watch):
    on a terminal rich's live view of view(); otherwise line(last) once a refresh, `last` the newest msg_id message
    (a fresh one awaited up to wait_s)."""
    n = int(round(seconds * hz)) if seconds > 0 else -1
    link = session.require_link()
    if not out_is_terminal:
        last = link.latest.get(msg_id)
        while n:
            session.sleep(1.0 / hz)
            t_ms = last.values[0] if last is not None else -1
            last = link.wait_for(lambda m: m.msg_id == msg_id and m.values[0] > t_ms, wait_s, past=True) or last
            session.say(line(last))
            n -= 1
        return
    from rich.console import Console
    from rich.live import Live

    try:
        with Live(view(), console=Console(file=session.out), refresh_per_second=hz, transient=False) as shown:
            while n:
                session.sleep(1.0 / hz)
                if session.lost():
                    break
                shown.update(view())
                n -= 1
    except KeyboardInterrupt:  # Ctrl-C ends the view, not the console
        pass
