# Runs under the MicroPython unix port (ddr bench --calibrate): the time of every firmware path the simulator
# charges to the slave's CPU, and of the reference loops whose ESP8266 times are published, on this machine.
# Prints one JSON object {"ref_us": {...}, "unix_us": {...}}, microseconds per iteration; ddr.cpucal turns it into
# board microseconds (docs/cpu.md). Each figure is the best of several repetitions, the loop's own cost taken out.
import gc
import io
import json
import time

import micropython

from common import frame
from common import messages as M
from sim.hal import GpioPort, SimPin, SimPWM, PwmBank
from slave import app
from slave import pins as P
from slave.node import SlaveNode

from bench_handler_upy import FORWARD, decoders  # (beside this script: the same decoders, timed directly there)

REPEAT = 5


def best(f, n, arg=None):
    t = 1 << 30
    for _ in range(REPEAT):
        gc.collect()  # a heap full of the last run's garbage would charge this one for a collection
        t0 = time.ticks_us()
        f(n, arg)
        d = time.ticks_diff(time.ticks_us(), t0)
        if d < t:
            t = d
    return t / n


# --- the reference: shaoziyang/micropython_benchmarks' six loops (a, b locals, 10^6 iterations on the board) ----

def int_add(n, _, a=12345, b=56789):
    for i in range(n):
        s = a + b


def float_add(n, _, a=1234.5678, b=5678.1234):
    for i in range(n):
        s = a + b


def int_mul(n, _, a=12345, b=56789):
    for i in range(n):
        s = a * b


def float_mul(n, _, a=1234.5678, b=5678.1234):
    for i in range(n):
        s = a * b


def int_div(n, _, a=123456, b=567):
    for i in range(n):
        s = a // b


def float_div(n, _, a=12345.678, b=56.789):
    for i in range(n):
        s = a / b


# --- scheduled encoder callbacks: micropython.schedule() + dispatch + the real handler -----------------------------

_sched = micropython.schedule


def regs_only(n, arg):
    regs, seq, h, pin = arg
    for i in range(n):
        regs[0] = seq[i & 3]


def regs_sched(n, arg):
    regs, seq, h, pin = arg
    for i in range(n):
        regs[0] = seq[i & 3]
        _sched(h, pin)


def callbacks(out):
    for mode, path, port, pa, _ in decoders():
        arg = (port.regs, FORWARD[mode], pa.handler, pa)
        out["callback_x%d_%s" % (mode, path)] = best(regs_sched, 50000, arg) - best(regs_only, 50000, arg)


# --- the slave node's passes --------------------------------------------------------------------------------------

class NullStore:
    def load(self):
        return None, False

    def save(self, config, gains_e4):
        pass


class Uart:
    """readinto is a C method as on the board (io.BytesIO's: 0 rather than None when nothing is waiting)."""

    def __init__(self):
        self.readinto = io.BytesIO(b"").readinto

    def write(self, data):
        return len(data)


def make_node():
    clock = time  # the board's clock calls are C functions: a Python stand-in would overcharge every pass
    port = GpioPort()
    bank = PwmBank()
    hw = {"clock": clock, "port": port.regs, "addr": 0,
          "enc_l": (SimPin(port, P.ENC_L_A), SimPin(port, P.ENC_L_B), P.ENC_L_A, P.ENC_L_B),
          "enc_r": (SimPin(port, P.ENC_R_A), SimPin(port, P.ENC_R_B), P.ENC_R_A, P.ENC_R_B),
          "pwm_l": SimPWM(bank, SimPin(port, P.PWM_L, 1, 0)), "pwm_r": SimPWM(bank, SimPin(port, P.PWM_R, 1, 0)),
          "dir_l": SimPin(port, P.DIR_L, 1, 0), "dir_r": SimPin(port, P.DIR_R, 1, 0), "hard": P.HARD_IRQ}
    uart = Uart()
    node = SlaveNode(uart, clock, lambda ov: app.build(hw, ov), NullStore())
    return node, uart, clock, hw


def frames(msg_id, values, k, flags=0):
    e = M.Encoder()
    return b"".join(bytes(e.encode(msg_id, values, flags)) for _ in range(k))


def rx_cost(node, uart, stream, k, n_bytes):
    """Per frame: pumping `k` frames of `n_bytes` wire bytes each through the node's reader."""
    one = bytearray(1)
    parser = node.parser

    def run(n, _):
        for _ in range(n):
            readinto = io.BytesIO(stream).readinto
            while parser.pump(readinto, one, 1 << 20):
                pass

    return best(run, 20) / k


def node_paths(out):
    node, uart, clock, hw = make_node()
    period = node.loop.period_us
    node._enter(M.ARMED)
    node.loop.set_setpoints(20.0, -20.0)
    node._sp[0] = 20.0
    node._sp[1] = -20.0
    node._cmd_live = True

    loop = node.loop
    ticks_us = time.ticks_us
    ticks_ms = time.ticks_ms

    def ticks(n, _):
        for _ in range(n):
            loop._next = ticks_us()  # due now
            node._last_frame = ticks_ms()  # keep the link alive: stay ARMED
            node._cmd_deadline = node._last_frame + 1000
            node._tick_pass()

    def telemetry(n, _):
        now = clock.ticks_ms()
        for _ in range(n):
            node._telemetry(now)

    out["telemetry"] = best(telemetry, 2000)
    out["heartbeat"] = best(lambda n, _: [node._heartbeat() for _ in range(n)], 2000)
    out["link_stats"] = best(lambda n, _: [node._link_stats() for _ in range(n)], 2000)
    node._err_pending = 0
    # what the tick passes send besides: TELEMETRY every other tick, HEARTBEAT one in 20, LINK_STATS one in 100
    out["tick"] = best(ticks, 2000) - out["telemetry"] / 2 - out["heartbeat"] / 20 - out["link_stats"] / 100

    def passes(n, _):
        for _ in range(n):
            node.poll()

    loop._next = time.ticks_add(ticks_us(), 1 << 28)  # the next tick far away: idle passes
    out["pass_idle"] = best(passes, 5000)
    loop._next = time.ticks_add(ticks_us(), 1 << 28)
    guard = node.LINK_GUARD_US if hasattr(node, "LINK_GUARD_US") else 3000

    def guarded(n, _):
        for _ in range(n):
            loop._next = ticks_us() + 1000  # inside the guard: the pass stops at once
            node.poll()

    def due_only(n, _):
        for _ in range(n):
            loop._next = ticks_us() + 1000

    out["pass_guard"] = best(guarded, 5000) - best(due_only, 5000)

    def call(f, args):
        def run(n, _):
            for _ in range(n):
                f(*args)
        return best(run, 2000)

    out["tx_ACK"] = call(node._ack, (M.SET_MODE, 1, 0))
    for name, msg_id, values in (("ERROR", M.ERROR, (2, 0, 1)),
                                 ("GAINS", M.GAINS, (0, 519000, 8650000, 300000)),
                                 ("CONFIG", M.CONFIG, (1, 0, 2, 100, 2, 300, 1023, 0))):
        out["tx_" + name] = call(node._send, (msg_id, values))
    # received: bytes that end no frame, then whole frames (their bytes and any reply taken out)
    junk = b"\x55" * 200
    out["rx_byte"] = rx_cost(node, uart, junk, len(junk), 0)
    k = 40
    for name, msg_id, values, flags, reply in (
            ("SET_SPEED", M.SET_SPEED, (2000, -2000, 300), 0, None),
            ("HEARTBEAT", M.HEARTBEAT, (1, 0, 0, 0), 0, None),
            ("SET_MODE", M.SET_MODE, (M.ARMED, 0), frame.FLAG_ACK_REQ, "tx_ACK"),
            ("GET_GAINS", M.GET_GAINS, (0,), 0, "tx_GAINS"),
            ("GET_CONFIG", M.GET_CONFIG, (0,), 0, "tx_CONFIG"),
            ("ESTOP", M.ESTOP, (1,), 0, None)):
        stream = frames(msg_id, values, k, flags)
        n_bytes = len(stream) // k
        if name == "SET_SPEED":
            node._enter(M.ARMED)
        per = rx_cost(node, uart, stream, k, n_bytes)
        out["rx_" + name] = per - n_bytes * out["rx_byte"] - (out[reply] if reply else 0.0)
    node._enter(M.DISARMED)
    for name, msg_id, values in (("SET_GAINS", M.SET_GAINS, (2, 519000, 8650000, 300000)),
                                 ("SET_CONFIG", M.SET_CONFIG, (1, 0, 2, 100, 2, 300, 1023, 0))):
        stream = frames(msg_id, values, 5, frame.FLAG_ACK_REQ)
        n_bytes = len(stream) // 5
        out["rx_" + name] = rx_cost(node, uart, stream, 5, n_bytes) - n_bytes * out["rx_byte"] - out["tx_ACK"]
    bad = bytearray(frames(M.SET_SPEED, (1, 2, 3), 1))
    bad[5] ^= 0x40
    out["rx_rejected"] = rx_cost(node, uart, bytes(bad) * 20, 20, len(bad)) - len(bad) * out["rx_byte"]


def reference(ref):
    for f in (int_add, float_add, int_mul, float_mul, int_div, float_div):
        t = best(f, 200000)
        if t < ref.get(f.__name__, 1e9):
            ref[f.__name__] = t


def main():
    ref = {}
    reference(ref)  # before and after the paths, the best of both: a machine that slows down in between
    unix = {}       # then charges neither side alone
    callbacks(unix)
    node_paths(unix)
    reference(ref)
    print(json.dumps({"ref_us": ref, "unix_us": unix}))


main()
