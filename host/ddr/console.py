# ddr console: command tables, the session (link, reconnect, keepalive, link-loss reporting) and its two front
# ends: prompt_toolkit for a person (completion, history, a live status bar) and plain lines from a script.
# The slave's commands are a table (ddr.console_slave), the master's another (ddr.console_master); choose() picks.
import os
import shlex
import signal
import sys
import threading
import time

from common import messages as M
from ddr import ports
from ddr.errors import DdrError
from ddr.link import LinkError


class ConsoleError(DdrError):
    """A command used wrongly: one line, the console goes on."""


class Command:
    """One console command. run(session, args) does the work and prints through session.say(); it raises
    ConsoleError or LinkError for a one-line failure. complete(session, args) gives the candidates for the next
    argument after args."""

    def __init__(self, name, run, usage="", summary="", details="", complete=None, needs_link=True):
        self.name = name
        self.run = run
        self.usage = usage
        self.summary = summary
        self.details = details
        self.complete = complete
        self.needs_link = needs_link


class CommandTable:
    """The commands for one board. status(session) is its part of the live status bar; on_start(session) runs once
    the console has connected (the master's says when the link is read-only); on_exit(session) runs as the console
    closes (the slave's disarms a moving robot)."""

    def __init__(self, title, commands, status=None, on_exit=None, on_start=None):
        self.title = title
        self.commands = commands
        self.status = status
        self.on_exit = on_exit
        self.on_start = on_start


class Session:
    """One console session: the command tables, the link (opened by open_link(url)), what it prints to `out`.
    sleep(seconds) is how commands that take time wait (tests pass the simulator's advance); keepalive_hz > 0 sends
    HEARTBEATs from a thread so the slave's 500 ms link watchdog does not trip while a person types."""

    def __init__(self, tables, open_link, url, out=None, sleep=time.sleep, keepalive_hz=5.0):
        mine = {c.name for table in tables for c in table.commands}  # a board's command may stand for a builtin
        self.tables = [CommandTable("console", [c for c in BUILTINS if c.name not in mine])] + list(tables)
        self.commands = {}
        for table in self.tables:
            for c in table.commands:
                if c.name in self.commands:
                    raise ValueError("console command %r is in two tables" % c.name)
                self.commands[c.name] = c
        self.open_link = open_link
        self.url = url
        self.out = out or sys.stdout
        self.sleep = sleep
        self.keepalive_hz = keepalive_hz
        self.link = None
        self.quit = False
        self.interrupted = None  # the KeyboardInterrupt (Ctrl-C) or Terminated a command was stopped by
        self._say_lock = threading.Lock()
        self._keepalive = None
        self._t0 = time.monotonic()

    # output and link state ---------------------------------------------------------------------------------------

    def say(self, text=""):
        with self._say_lock:
            self.out.write(text + "\n")
            self.out.flush()

    def connect(self, url=None):
        """Open url (default: the last one that worked); self.url changes only once it opened."""
        self.disconnect()
        url = url or self.url
        self.link = self.open_link(url)  # LinkError: cannot open (self.url stays the last that worked)
        self.url = url
        if self.keepalive_hz > 0 and self._keepalive is None:
            self._keepalive = threading.Thread(target=self._keep_alive, name="ddr-console-keepalive", daemon=True)
            self._keepalive.start()

    def disconnect(self):
        link, self.link = self.link, None
        if link is not None:
            try:
                link.close()
            except Exception:  # a vanished device may fail to close; it is gone either way
                pass

    def lost(self):
        """Why the link is gone (the reader thread's error), or None while it works."""
        return getattr(self.link, "error", None) if self.link is not None else None

    def _report_lost(self, why):
        self.say("link lost: %s: %s (reconnect when it is back)" % (self.url, ports.plain_reason(why)))
        self.disconnect()

    def require_link(self):
        if self.link is None:
            raise ConsoleError("not connected: reconnect [URL]")
        return self.link

    def _keep_alive(self):
        while not self.quit:
            link = self.link
            if link is not None and not self.lost():
                try:
                    uptime = int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF
                    link.send(M.HEARTBEAT, (uptime, M.DISARMED, 0, 0))
                except LinkError:
                    pass  # reported by the next command (or the status bar)
            time.sleep(1.0 / self.keepalive_hz)

    def latest(self, msg_id):
        link = self.link
        return link.latest.get(msg_id) if link is not None else None

    def known_mode(self):
        """The slave's mode from its newest TELEMETRY or HEARTBEAT, or None."""
        msgs = [m for m in (self.latest(M.TELEMETRY), self.latest(M.HEARTBEAT)) if m is not None]
        if not msgs:
            return None
        newest = max(msgs, key=lambda m: m.t_rx)
        return newest.values[9] if newest.msg_id == M.TELEMETRY else newest.values[1]

    # running commands --------------------------------------------------------------------------------------------

    def execute(self, line):
        """Run one command line; True if it succeeded. Every failure is one line and the session goes on."""
        try:
            words = shlex.split(line, comments=True)
        except ValueError as exc:
            self.say("error: %s" % exc)
            return False
        if not words:
            return True
        cmd = self.commands.get(words[0])
        if cmd is None:
            self.say("error: unknown command %r (help lists them)" % words[0])
            return False
        if cmd.needs_link and self.link is not None and self.lost():
            self._report_lost(self.lost())
            return False
        try:
            if cmd.needs_link:
                self.require_link()
            cmd.run(self, words[1:])
            return True
        except LinkError as exc:
            why = self.lost() or (str(exc) if str(exc).startswith("write failed") else None)
            if why:
                self._report_lost(why)
            else:
                self.say("error: %s" % exc)
        except DdrError as exc:
            self.say("error: %s" % exc)
        except KeyboardInterrupt as exc:
            self.say("interrupted")
            self.interrupted = exc
            if isinstance(exc, Terminated):
                raise
        return False

    def completions(self, text):
        """Candidates for the word being typed at the end of `text` (the first word: command names)."""
        words = text.split()
        if not text or text[-1].isspace():
            words.append("")
        if len(words) == 1:
            return sorted(n for n in self.commands if n.startswith(words[0]))
        cmd = self.commands.get(words[0])
        if cmd is None or cmd.complete is None:
            return []
        return [c for c in cmd.complete(self, words[1:-1]) if c.startswith(words[-1])]

    def close(self):
        self.quit = True
        self.disconnect()

    def run_script(self, lines, echo=True):
        """Commands from lines (stdin that is not a terminal); returns the exit code: 1 if any command failed."""
        failed = False
        for line in lines:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            if echo:
                self.say("> " + line)
            failed |= not self.execute(line)
            if self.interrupted is not None:  # Ctrl-C ends a script (the rest was written for a robot that moved)
                return 130
            if self.quit:
                break
        return 1 if failed else 0

    def run_interactive(self):
        """A person at a terminal: prompt_toolkit with completion, history and a live status bar."""
        from prompt_toolkit import PromptSession
        from prompt_toolkit.completion import Completer, Completion
        from prompt_toolkit.history import FileHistory, InMemoryHistory
        from prompt_toolkit.patch_stdout import patch_stdout

        session = self

        class _Completer(Completer):
            def get_completions(self, document, complete_event):
                word = document.get_word_before_cursor(WORD=True)
                for c in session.completions(document.text_before_cursor):
                    yield Completion(c, start_position=-len(word))

        path = os.path.expanduser("~/.ddr_console_history")
        try:
            open(path, "a").close()
            history = FileHistory(path)
        except OSError:
            history = InMemoryHistory()

        def toolbar():
            if self.link is None:
                return " not connected: reconnect [URL]"
            if self.lost():
                return " link lost: %s" % self.lost()
            return " " + " | ".join(t.status(self) for t in self.tables if t.status is not None)

        prompt = PromptSession(history=history, completer=_Completer(), bottom_toolbar=toolbar, refresh_interval=0.3)
        failed = False
        with patch_stdout(raw=True):
            self.say("connected to %s; help lists the commands, Tab completes, Ctrl-D quits" % self.url)
            while not self.quit:
                try:
                    line = prompt.prompt("ddr> ")
                except Terminated:
                    raise
                except KeyboardInterrupt:
                    continue
                except EOFError:
                    break
                failed |= not self.execute(line)
        return 1 if failed else 0


# the console's own commands ------------------------------------------------------------------------------------

def _help(s, args):
    if args:
        cmd = s.commands.get(args[0])
        if cmd is None:
            raise ConsoleError("no command %r (help lists them)" % args[0])
        s.say("%s %s" % (cmd.name, cmd.usage) if cmd.usage else cmd.name)
        s.say("  " + cmd.summary)
        for line in cmd.details.splitlines():
            s.say("  " + line)
        return
    for table in s.tables:
        s.say("%s commands:" % table.title)
        for c in table.commands:
            usage = ("%s %s" % (c.name, c.usage)).strip()
            if len(usage) > 30:
                s.say("  " + usage)
                usage = ""
            s.say("  %-30s %s" % (usage, c.summary))
    s.say("help COMMAND says more")


def _reconnect(s, args):
    if len(args) > 1:
        raise ConsoleError("usage: reconnect [URL]")
    try:
        s.connect(args[0] if args else None)
    except LinkError as exc:
        raise ConsoleError(str(exc)) from None
    s.say("connected to %s" % s.url)


def _wait(s, args):
    seconds = number(args[0] if len(args) == 1 else None, "wait SECONDS", 0.0, 3600.0)
    s.sleep(seconds)


def _quit(s, args):
    s.quit = True


def number(text, what, lo, hi):
    """A finite number within [lo, hi] from a command argument, or a ConsoleError naming what was wanted."""
    try:
        v = float(text) if text is not None else float("nan")
    except ValueError:
        v = float("nan")
    if not lo <= v <= hi:
        raise ConsoleError("%s: a number from %g to %g, got %r" % (what, lo, hi, text))
    return v


BUILTINS = [
    Command("help", _help, "[COMMAND]", "list the commands, or say more about one", needs_link=False,
            complete=lambda s, args: [] if args else sorted(s.commands)),
    Command("reconnect", _reconnect, "[URL]", "close the link and open it again (or another URL)", needs_link=False),
    Command("wait", _wait, "SECONDS", "pause a script (the link stays alive)", needs_link=False),
    Command("quit", _quit, "", "leave the console (Ctrl-D too); an ARMED or BENCH slave is disarmed first",
            needs_link=False),
]


def open_serial(ack_timeout_s=None, retries=None, baudrate=115200):
    """A link factory for Session: SerialLink over a pyserial URL."""
    from ddr.link import SerialLink

    kw = {"baudrate": baudrate}
    if ack_timeout_s is not None:
        kw["ack_timeout_s"] = ack_timeout_s
    if retries is not None:
        kw["retries"] = retries
    return lambda url: SerialLink(url, **kw)


def choose(url, key_file=None, baudrate=115200):
    """(tables, open_link, keepalive_hz) for the board at url: the master's when a socket:// port answers with the
    host link's HELLO (its key from key_file, else ddr.link.load_key's defaults), else the slave's."""
    if url.startswith("socket://"):
        from ddr import console_master
        from ddr.link import load_key

        key = load_key(key_file)
        first = console_master.probe(url, key)
        if first is not None:  # (RobotLink sends its own heartbeats, and only once it controls the robot)
            return [console_master.TABLE], console_master.open_link(key, first), 0.0
    from ddr import console_slave

    return [console_slave.TABLE], open_serial(baudrate=baudrate), 5.0


class Terminated(KeyboardInterrupt):
    """SIGTERM: stops a command as Ctrl-C does, and ends the console (disarming first) even at its prompt."""


def _raise_terminated(signum, frame):
    raise Terminated()


def _on_sigterm():
    """SIGTERM raises Terminated from here on (the main thread only); returns the handler to restore, or None."""
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread (a test's console): signals are not ours to take
        return None


def run(tables, url, stdin=None, out=None, keepalive_hz=5.0, open_link=None, sleep=time.sleep):
    """ddr console: connect, then a prompt on a terminal or the commands in stdin; the exit code (130 after
    Ctrl-C in a script, 143 after SIGTERM: the board's table disarms it first, as on quit)."""
    stdin = stdin or sys.stdin
    s = Session(tables, open_link or open_serial(), url, out=out, sleep=sleep, keepalive_hz=keepalive_hz)
    s.connect()  # LinkError (a DdrError): one line, exit 2
    previous = _on_sigterm()
    try:
        try:
            for table in s.tables:
                if table.on_start is not None:
                    table.on_start(s)
            if stdin.isatty() and (out or sys.stdout).isatty():
                rc = s.run_interactive()
            else:
                rc = s.run_script(stdin)
        except Terminated:
            rc = 143
        except KeyboardInterrupt:  # Ctrl-C between a script's commands
            rc = 130
        for table in s.tables:
            if table.on_exit is not None and s.link is not None and not s.lost():
                try:
                    table.on_exit(s)
                except DdrError as exc:
                    s.say("error: %s" % exc)
        return rc
    finally:
        s.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)

