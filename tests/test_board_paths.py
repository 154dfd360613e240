# The slave's board-only paths under the MicroPython unix port: main.py -> board.run() on the fake machine, os and
# time of sim/upy_board (tests/upy/board_run.py): the REPL escape, a reset under master traffic, and every main-loop
# pass allocation-free in every mode; and run() surviving a failed start. A missing micropython fails, never skips.
#
# What the allocation test proves, and what it does not:
# - Each pass runs once with GC off to see whether it leaves anything on the heap, then the whole deterministic run
#   again from power-up: every pass that left nothing (about 97 % of them) runs under micropython.heap_lock(), where
#   any allocation raises MemoryError out of poll() (SlaveNode.reraise); encoder callbacks run inside those passes
#   too, scheduled as on the board. That is the proof, in each of the five modes.
# - The other passes cannot be locked on the unix port, whose floats are heap objects (on the ESP8266 they are not:
#   MICROPY_OBJ_REPR_C): control ticks, TELEMETRY, SET_SPEED's conversion to rad/s. They run between two dumps of
#   the heap's allocation table (micropython.mem_info(1)), compared here: a pass passes if every block it took
#   holds a float. An object allocated and freed again within such a pass would not show (heap_lock would catch it).
# - Not seen at all: ints of 2**30 or more, which are heap objects on the board only (31-bit small ints). The fakes
#   return none (ticks and GPIO_IN stay below 2**30) and the firmware masks what it computes from them; an encoder
#   count passes 2**30 after about a day at top speed. Nor the VM's frames for functions with more than 11 words
#   of state: taken from the heap and given back on every call, with or without the lock (on the board too).
# - Allowed: passes that handle an operator's command (SET_MODE, ESTOP, gains, config), and the KNOWN ones below,
#   until they are fixed.
import os
import re
import subprocess
from collections import Counter

from common import messages as M
from ddr import protocol
from test_micropython import ROOT, tool

MAIN = str(ROOT / "firmware/slave/main.py")
SCRIPT = str(ROOT / "tests/upy/board_run.py")
HEAPSIZE = "480k"  # the script keeps two boots' worth of state and its own census (not a board figure)
COMMANDS = {M.SET_MODE, M.ESTOP, M.SET_GAINS, M.GET_GAINS, M.SET_CONFIG, M.GET_CONFIG}
# Passes that still allocate on the board, and why (none since the encoders send with write(buf, n): LINK_STATS
# and ERROR, the last two, made their frame's view then). The test fails once one of them no longer allocates, so
# that it comes off this list.
KNOWN = ()  # type: tuple


def known(mode, after, tx):
    if M.LINK_STATS in tx:
        return "LINK_STATS"
    if M.ERROR in tx:
        return "ERROR"
    if after == "FAILSAFE" and mode != after:
        return "enter FAILSAFE"
    return None


NAMES = {name: i for i, name in enumerate(protocol.SLAVE_MODES)}


def board_run(tmp_path, what):
    env = dict(os.environ, MICROPYPATH="%s:%s" % (ROOT / "sim/upy_board", ROOT / "firmware"))
    p = subprocess.run([tool("micropython"), "-X", "heapsize=" + HEAPSIZE, SCRIPT, what, MAIN], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, (p.stdout + p.stderr)[-4000:]
    return p.stdout


def test_the_jumper_leaves_the_repl_on_uart0_and_the_motors_off(tmp_path):
    assert "board_run escape: ok" in board_run(tmp_path, "escape")


def test_a_reset_under_master_traffic_comes_up_serving_the_link(tmp_path):
    out = board_run(tmp_path, "traffic")
    assert "board_run traffic: ok" in out
    assert (tmp_path / "slave.json").exists()  # the gains, through Store(os) on the fake os


def test_a_failed_start_or_a_stray_ctrl_c_stops_the_motors_and_starts_again(tmp_path):
    assert "board_run faults: ok" in board_run(tmp_path, "faults")


_ROW = re.compile(r"([0-9a-f]{8}): (.*)$")
_RECORD = re.compile(r"pass (\d+) bytes=(\d+) mode=(\w+) after=(\w+) tick=(\d+) rx=([\d,]*) tx=([\d,]*)$")


def tables(out):
    """Each allocation table mem_info(1) printed, in order: {(row offset, column): block kind} ('.' free, '=' tail
    of an object, 'F' float, 'T' tuple, 'L' list, 'D' dict, 'S' str or bytes, 'A' array, 'B' function, 'h' other).
    Rows of free blocks that it abbreviates are simply absent."""
    found = []
    table = None
    for line in out.split("\n"):
        if line.startswith("GC memory layout"):
            table = {}
            found.append(table)
            continue
        m = _ROW.match(line)
        if table is not None and m:
            row = int(m.group(1), 16)
            for col, kind in enumerate(m.group(2)):
                table[(row, col)] = kind
        elif "lines all free" not in line:
            table = None
    return found


def changes(before, after):
    """Counter of (kind before, kind after) over the blocks that changed."""
    c = Counter()
    for key in set(before) | set(after):
        a = before.get(key, ".")
        b = after.get(key, ".")
        if a != b:
            c[(a, b)] += 1
    return c


def test_every_main_loop_pass_is_allocation_free_in_every_mode(tmp_path):
    out = board_run(tmp_path, "passes")
    summary = [line for line in out.split("\n") if line.startswith("board_run passes: ok")]
    assert summary, out[-2000:]
    records = [_RECORD.match(line) for line in out.split("\n") if line.startswith("pass ")]
    dumps = tables(out)
    assert len(dumps) == 2 * len(records) and records
    floats = Counter()  # float-only passes, by mode
    commands = []
    seen_known = set()
    failures = []
    for i, r in enumerate(records):
        k, _, mode, after, tick, rx, tx = r.groups()
        rx = [int(x) for x in rx.split(",") if x]
        tx = [int(x) for x in tx.split(",") if x]
        diff = changes(dumps[2 * i], dumps[2 * i + 1])
        made = Counter(kind for (was, kind), n in diff.items() for _ in range(n) if was == "." and kind != "=")
        if not diff or set(diff) == {(".", "F")}:
            floats[mode] += 1
        elif COMMANDS.intersection(rx):
            commands.append((mode, rx, dict(made)))
        elif known(mode, after, tx) in KNOWN:
            seen_known.add(known(mode, after, tx))
        else:
            failures.append("pass %s (%s -> %s, tick %s, rx %s, tx %s): %s" % (k, mode, after, tick, rx, tx, dict(diff)))
    assert not failures, "\n".join(failures[:20])
    # the heap-table passes cover the control tick in every mode, the heap_lock passes everything else
    assert set(floats) == set(NAMES), floats
    assert seen_known == set(KNOWN), "no longer allocating, take off KNOWN: %s" % sorted(set(KNOWN) - seen_known)
    assert len(commands) == 4, commands  # SET_MODE ARMED, BENCH, DISARMED and the ESTOP: they may allocate
    locked = re.search(r"by mode [A-Z/]+: ([\d/]+)\)", summary[0]).group(1).split("/")
    assert all(int(n) > 0 for n in locked), summary[0]
