# Run under the MicroPython unix port, sim/upy_board first on MICROPYPATH, in an empty directory: the slave's own boot
# and main loop (firmware/slave/main.py -> board.run()) on the fake machine, os and time of sim/upy_board.
# Usage: board_run.py escape|traffic|passes MAIN_PY
#   escape   GPIO16 jumper fitted: main.py returns at once, the REPL keeps UART0, both enables stay at duty 0.
#   traffic  a reset while the master talks at full rate: main.py boots through it, acknowledges SET_GAINS (saved
#            through Store(os)) and SET_MODE, follows the master, fails safe when it falls silent; a second boot
#            reads the gains back.
#   faults   the first build fails, and later a KeyboardInterrupt comes out of a UART read: board.run() stops the
#            motors, builds the node again a second later and serves the link, never leaving main.py.
#   passes   every main-loop pass in every mode, stepped one at a time: prints one record per pass that is not
#            run under heap_lock() (tests/test_board_paths.py reads them, and says what this does and does not prove).
import gc
import sys
from array import array

import micropython

import time  # the fake clock (sim/upy_board)
import world
from common import frame
from common import messages as M

MODE = sys.argv[1]
MAIN_PY = sys.argv[2]
NAMES = ("DISARMED", "ARMED", "BENCH", "FAILSAFE", "ESTOP")  # the slave's modes by number (ddr.protocol.SLAVE_MODES)


def boot_main():
    """main.py as the board runs it: a script, in fresh globals."""
    with open(MAIN_PY) as f:
        src = f.read()
    # (exec of the source, not of compile()'s code: the ESP8266 build has no compile(), and these runs go on the 32-bit
    # build configured like it too)
    exec(src, {"__name__": "__main__"})


class Master:
    """The other end of UART0: frames out on the line, the slave's frames decoded as they come back."""

    def __init__(self):
        self.enc = M.Encoder()
        self.sent = []  # msg ids, in order
        self.got = []  # (msg_id, values)
        self.parser = frame.Parser(self._got, M.SCHEMAS, M.SIZES)

    def _got(self, msg_id, seq, flags, body, n):
        self.got.append((msg_id, M.unpack(msg_id, body)))

    def send(self, msg_id, values, flags=0, at_ms=-1):
        world.line.send(bytes(self.enc.encode(msg_id, values, flags)), -1 if at_ms < 0 else at_ms * 1000)
        self.sent.append(msg_id)

    def receive(self):
        """The ids of the frames that came back since the last call."""
        k = len(self.got)
        self.parser.feed(world.line.take_tx())
        return [g[0] for g in self.got[k:]]

    def acks(self, msg_id):
        return [v[2] for i, v in self.got if i == M.ACK and v[0] == msg_id]

    def heartbeat_modes(self):
        return [v[1] for i, v in self.got if i == M.HEARTBEAT]


# escape ---------------------------------------------------------------------------------------------------------

def escape():
    world.power_up(jumper=True)
    boot_main()  # returns: the board is at the REPL
    assert world.log == ["PWM(13, freq=1000, duty=0)", "PWM(15, freq=1000, duty=0)", "Pin(16).value() -> 0"], world.log
    assert world.dupterm_slots[1] == "REPL" and world.cpu_hz == 80000000
    assert world.gpio.pwm_high == 0  # both enables at duty 0
    print("board_run escape: ok; the jumper leaves the REPL on UART0 and the motors off")


# traffic --------------------------------------------------------------------------------------------------------

BOOT_MS = 200  # the master has been talking this long when the slave comes out of reset
GAINS = (500000, 8000000, 300000)  # kp 50, ki 800, awc 30 (x 10^-4)


def master_script(m, t_ms, boot_ms):
    """The master's planned traffic: SET_SPEED at 50 Hz and HEARTBEAT at 20 Hz, always (a slave that is not armed
    refuses the speeds: BAD_STATE, unacknowledged as they ask for no ACK); SET_GAINS then SET_MODE ARMED shortly
    after the slave has booted; silence from 600 ms after boot, so that the slave fails safe."""
    if t_ms >= boot_ms + 600:
        return
    if t_ms % 20 == 0:
        m.send(M.SET_SPEED, (1500 + t_ms % 7, -1500 - t_ms % 5, 300), 0, t_ms)
    if t_ms % 50 == 10:
        m.send(M.HEARTBEAT, (t_ms, M.ARMED, 0, 0), 0, t_ms)
    if t_ms == boot_ms + 25:
        m.send(M.SET_GAINS, (2,) + GAINS, frame.FLAG_ACK_REQ, t_ms)
    if t_ms == boot_ms + 45:
        m.send(M.SET_MODE, (M.ARMED, 0), frame.FLAG_ACK_REQ, t_ms)


def run_board(m, boot_ms, run_ms):
    """Power up with the master already talking for boot_ms, run main.py until the power is cut at run_ms. The
    master does not listen, so its whole script goes on the line at once, each byte arriving at its own time. In
    this run nobody steps the passes: each clock read stands for 50 us of firmware time."""
    world.power_up(cut_at_us=run_ms * 1000, read_cost_us=50)
    for t in range(run_ms):
        master_script(m, t, boot_ms)
    time.advance(boot_ms * 1000)  # out of reset: the ROM boot, MicroPython's start, boot.py (if any)
    try:
        boot_main()
    except SystemExit:  # the power cut
        pass


def traffic():
    m = Master()
    run_board(m, BOOT_MS, BOOT_MS + 1300)
    m.receive()
    log = world.log
    assert log[:6] == ["PWM(13, freq=1000, duty=0)", "PWM(15, freq=1000, duty=0)", "Pin(16).value() -> 1",
                       "dupterm(None, 1)", "freq(160000000)", "UART(0, 115200, rxbuf=256, timeout=0, timeout_char=1)"], log
    assert log[6] == "PWM.freq(1000)", log  # the pwm_freq setting, applied by the node's build
    line = world.line
    assert line.repl_bytes > 0 and line.repl_ctrl_c > 0, (line.repl_bytes, line.repl_ctrl_c)  # the hazard was real
    assert line.dropped == 0
    assert m.acks(M.SET_GAINS) == [M.OK] and m.acks(M.SET_MODE) == [M.OK], m.got[:10]
    modes = m.heartbeat_modes()
    assert modes[0] == M.DISARMED and M.ARMED in modes and modes[-1] == M.FAILSAFE, modes
    tlm = [v for i, v in m.got if i == M.TELEMETRY]
    assert [v for v in tlm if v[9] == M.ARMED and 1500 <= v[1] <= 1506], tlm  # the master's setpoint, obeyed
    assert tlm[-1][7] == 0 and tlm[-1][8] == 0 and world.gpio.pwm_high == 0  # FAILSAFE: both duties 0
    errors = [v[0] for i, v in m.got if i == M.ERROR]
    assert errors[0] == 2 and 3 in errors, errors  # defaults at boot (no settings file yet), then FAILSAFE
    # a second boot, master silent: the gains come back from the file Store(os) wrote, bit-exact
    m2 = Master()
    world.power_up(cut_at_us=300000, read_cost_us=50)
    m2.send(M.GET_GAINS, (0,))
    m2.send(M.GET_GAINS, (1,))
    try:
        boot_main()
    except SystemExit:
        pass
    m2.receive()
    gains = [v for i, v in m2.got if i == M.GAINS]
    assert gains == [(0,) + GAINS, (1,) + GAINS], gains
    assert not [v for i, v in m2.got if i == M.ERROR], m2.got  # no defaults flag: the file was good
    print("board_run traffic: ok; %d bytes (%d of them 0x03) went to the REPL before the boot took UART0; "
          "%d heartbeats, %d telemetry frames" % (line.repl_bytes, line.repl_ctrl_c, len(modes), len(tlm)))


# faults ---------------------------------------------------------------------------------------------------------

def faults():
    m = Master()
    world.power_up(cut_at_us=4200000, read_cost_us=50)
    world.faults["PWM.freq"] = [0, OSError]  # the node's first build fails
    world.faults["UART.readinto"] = [2500000, KeyboardInterrupt]  # what a Ctrl-C still pending in main.py would do
    for t in range(1500, 4200, 20):
        if t == 1500 or t == 3600:
            m.send(M.SET_MODE, (M.ARMED, 0), frame.FLAG_ACK_REQ, t)
        else:
            m.send(M.SET_SPEED, (1000, 1000, 300), 0, t)
    try:
        boot_main()
    except SystemExit:
        pass
    m.receive()
    assert world.log[6:] == ["raise OSError in PWM.freq", "sleep 1000 ms, motors off",  # no node for a second
                             "PWM.freq(1000)",  # the second node, armed at 1.5 s
                             "raise KeyboardInterrupt in UART.readinto", "sleep 1000 ms, motors off",  # halted first
                             "PWM.freq(1000)"], world.log  # the third node
    assert m.acks(M.SET_MODE) == [M.OK, M.OK], m.got  # armed by the second node and by the third
    tlm = [v for i, v in m.got if i == M.TELEMETRY]
    k = [i for i in range(1, len(tlm)) if tlm[i][0] < tlm[i - 1][0]]  # where the node's clock starts again
    assert len(k) == 1 and tlm[k[0] - 1][7] != 0 and tlm[k[0]][7] == 0, tlm  # driving, then a new node, at rest
    assert tlm[-1][9] == M.ARMED and tlm[-1][7] != 0, tlm[-1]  # and driving again once armed
    print("board_run faults: ok; a failed build and a KeyboardInterrupt each cost a second with the motors off")


# passes ---------------------------------------------------------------------------------------------------------

STEP_US = 250  # virtual time between passes: about what an idle pass costs on the board
MAX_TABLE_PASSES = 600  # of 9000: the passes that run float code (control ticks, TELEMETRY, SET_SPEED) are ~3 %
COMMANDS = (M.SET_MODE, M.ESTOP, M.SET_GAINS, M.GET_GAINS, M.SET_CONFIG, M.GET_CONFIG)


def phases(m, t_ms):
    """The master, per millisecond: each mode in turn, with the traffic it sees in service."""
    if t_ms < 150:  # DISARMED: heartbeats only
        if t_ms % 50 == 0:
            m.send(M.HEARTBEAT, (t_ms, 0, 0, 0))
    elif t_ms < 500:  # ARMED, commanded
        if t_ms == 150:
            m.send(M.SET_MODE, (M.ARMED, 0), frame.FLAG_ACK_REQ)
        elif t_ms % 20 == 0:
            m.send(M.SET_SPEED, (2000, -2000, 300))
        elif t_ms % 50 == 10:
            m.send(M.HEARTBEAT, (t_ms, 1, 0, 0))
    elif t_ms < 900:  # ARMED, the command stale: ramp to zero, then parked; heartbeats keep the link
        if t_ms % 50 == 10:
            m.send(M.HEARTBEAT, (t_ms, 1, 0, 0))
    elif t_ms < 1500:  # silence: FAILSAFE at 500 ms
        pass
    elif t_ms < 1800:  # BENCH
        if t_ms == 1500:
            m.send(M.SET_MODE, (M.BENCH, 0), frame.FLAG_ACK_REQ)
        elif t_ms % 20 == 0:
            m.send(M.SET_DUTY, (300, -300, 300))
        elif t_ms % 50 == 10:
            m.send(M.HEARTBEAT, (t_ms, 2, 0, 0))
    elif t_ms < 2100:  # ESTOPPED: refuses speeds, answers heartbeats
        if t_ms == 1800:
            m.send(M.ESTOP, (0,))
        elif t_ms % 20 == 0:
            m.send(M.SET_SPEED, (2000, -2000, 300))
        elif t_ms % 50 == 10:
            m.send(M.HEARTBEAT, (t_ms, 4, 0, 0))
    elif t_ms < 2250:  # DISARMED again
        if t_ms == 2100:
            m.send(M.SET_MODE, (M.DISARMED, 1), frame.FLAG_ACK_REQ)
        elif t_ms % 50 == 10:
            m.send(M.HEARTBEAT, (t_ms, 0, 0, 0))


END_MS = 2250


def wheels(step):
    """Encoder edges while the motors run: left forward, right backward, an A edge every 1 ms each (x1 counts on
    A rising: 500 counts/s, 8 rad/s, so the direction hint engages and releases)."""
    g = world.gpio
    if step % 4 == 0:
        a = (step // 4) & 1
        g.drive(4, a)  # left A; left B (5) stays low: forward
        g.drive(5, 0)
        g.drive(12, a)  # right A; right B (14) stays high: backward
        g.drive(14, 1)


def scenario(check, node):
    """Steps the board's main loop through every phase; check(k, m) runs pass k (m: the master). Returns the master,
    the number of passes and the modes seen."""
    m = Master()
    seen = set()
    step = 0
    t_ms = -1
    while True:
        now = time.now_us()
        if now // 1000 != t_ms:
            t_ms = now // 1000
            if t_ms >= END_MS:
                break
            phases(m, t_ms)
        if node.mode == M.ARMED or node.mode == M.BENCH:
            wheels(step)
        if gc.mem_free() < 40000:
            gc.collect()
        seen.add(node.mode)
        check(step, m)
        time.advance(STEP_US)
        step += 1
    return m, step, seen


def passes():
    from slave import board
    from slave.node import SlaveNode

    SlaveNode.reraise = True  # a MemoryError inside poll() must surface here, not turn into FAILSAFE
    serve = board.serve

    def boot():
        world.power_up()
        outputs = board.motors_off()  # the board's own steps, in run()'s order
        assert not board.maintenance_requested()
        node = board.start(board.take_uart(), outputs)
        return node

    # 1. census: the heap each pass leaves used, in bytes (GC off for the pass). Not micropython.mem_total(): it also
    # counts the VM's frames, which a call takes from the heap when the function's state passes 11 words and gives
    # back on return (py/objfun.c; under heap_lock() the VM puts them on the C stack instead)
    node = boot()
    census = array("H", bytes(2 * (END_MS * 1000 // STEP_US + 1)))  # made once (growing, it would fragment the heap)

    def measure(k, m):
        gc.disable()
        f0 = gc.mem_free()
        serve(node, 1)
        d = f0 - gc.mem_free()
        gc.enable()
        census[k] = d if d < 65535 else 65535
        m.receive()

    _, n, _ = scenario(measure, node)
    heavy = 0
    for k in range(n):
        if census[k]:
            heavy += 1
            last = k
    assert heavy <= MAX_TABLE_PASSES, "%d of %d passes leave objects on the heap (the last: pass %d), beyond what " \
        "the heap-table check is for: the control ticks, TELEMETRY and SET_SPEED" % (heavy, n, last)

    # 2. the same run again from power-up (it is deterministic): the passes that allocated nothing run under
    # heap_lock(), where any allocation raises; the others between two dumps of the heap's allocation table, which
    # tests/test_board_paths.py compares to tell floats (no heap objects on the ESP8266) from anything else
    node = boot()
    locked = [0] * 5
    tables = [0]
    frames0 = [0]

    def prove(k, m):
        mode = node.mode
        if census[k] == 0:
            micropython.heap_lock()
            try:
                serve(node, 1)
            finally:
                micropython.heap_unlock()
            locked[mode] += 1
            m.receive()
            frames0[0] = node.parser.frames
            return
        ticks = node.loop.ticks
        gc.collect()
        gc.disable()
        micropython.mem_info(1)
        f0 = gc.mem_free()
        serve(node, 1)
        d = f0 - gc.mem_free()
        micropython.mem_info(1)
        gc.enable()
        tx = m.receive()
        frames = node.parser.frames
        print("pass %d bytes=%d mode=%s after=%s tick=%d rx=%s tx=%s" % (
            k, d, NAMES[mode], NAMES[node.mode], node.loop.ticks - ticks,
            ",".join(str(i) for i in m.sent[frames0[0]:frames]), ",".join(str(i) for i in tx)))
        frames0[0] = frames
        tables[0] += 1

    m, n2, seen = scenario(prove, node)
    assert n2 == n
    assert seen == {M.DISARMED, M.ARMED, M.BENCH, M.FAILSAFE, M.ESTOPPED}, seen
    assert all(locked), locked  # heap_lock() passes in every mode
    assert world.gpio.irq_errors == 0 and world.gpio.served > 100, (world.gpio.irq_errors, world.gpio.served)
    assert m.acks(M.SET_MODE) == [M.OK, M.OK, M.OK] and m.acks(M.ESTOP) == [], m.got[:5]
    assert node.crashes == 0 and world.line.dropped == 0
    print("board_run passes: ok; %d passes, %d under heap_lock (by mode %s: %s), %d through the heap table; "
          "%d encoder callbacks" % (n, sum(locked), "/".join(NAMES), "/".join(str(c) for c in locked), tables[0],
                                    world.gpio.served))


{"escape": escape, "traffic": traffic, "faults": faults, "passes": passes}[MODE]()
