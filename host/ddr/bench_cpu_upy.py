# Runs under the MicroPython unix port (ddr bench --calibrate): the time of every firmware path the simulator
# charges to the slave's CPU and to the master's (the master_* paths), and of the reference loops whose ESP8266
# times are published, on this machine.
# Prints one JSON object {"ref_us": {...}, "unix_us": {...}, "detail_us": {...}}, microseconds per iteration (detail:
# the master's tick on each drive it is timed on, the dearer of which is its path); ddr.cpucal turns it into
# board microseconds (docs/cpu.md). Each figure is the best of several repetitions, the loop's own cost taken out.
import gc
import io
import json
import struct
import time

import micropython

from common import frame
from common import host_messages as H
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

    def write(self, data, n=-1):  # (the port's UART.write(buf[, max_len]))
        return len(data) if n < 0 else n


def make_node(uart=None):
    clock = time  # the board's clock calls are C functions: a Python stand-in would overcharge every pass
    port = GpioPort()
    bank = PwmBank()
    hw = {"clock": clock, "port": port.regs, "addr": 0,
          "enc_l": (SimPin(port, P.ENC_L_A), SimPin(port, P.ENC_L_B), P.ENC_L_A, P.ENC_L_B),
          "enc_r": (SimPin(port, P.ENC_R_A), SimPin(port, P.ENC_R_B), P.ENC_R_A, P.ENC_R_B),
          "pwm_l": SimPWM(bank, SimPin(port, P.PWM_L, 1, 0)), "pwm_r": SimPWM(bank, SimPin(port, P.PWM_R, 1, 0)),
          "dir_l": SimPin(port, P.DIR_L, 1, 0), "dir_r": SimPin(port, P.DIR_R, 1, 0), "hard": P.HARD_IRQ}
    uart = uart if uart is not None else Uart()
    node = SlaveNode(uart, clock, lambda ov: app.build(hw, ov), NullStore())
    return node, uart, clock, hw


def frames(msg_id, values, k, flags=0):
    e = M.Encoder()
    return b"".join(bytes(e.encode(msg_id, values, flags)) for _ in range(k))


def rx_cost(node, uart, stream, k, n_bytes):
    """Per frame: pumping `k` frames of `n_bytes` wire bytes each through the node's reader."""
    return pump_cost(node.parser, stream, k)


def pump_cost(parser, stream, k):
    """Per frame: pumping a stream of `k` frames through `parser` (frame.Parser.pump, as the boards read)."""
    one = bytearray(1)

    def run(n, _):
        for _ in range(n):
            readinto = io.BytesIO(stream).readinto
            while parser.pump(readinto, one, 1 << 20, False):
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
        out["tx_" + name] = call(node._send, (msg_id, values, 0))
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


# --- the master node's passes --------------------------------------------------------------------------------------
#
# The master runs on the same clock calls as the slave (the time module's: C functions, as on the board) and a fake
# UART. It is brought up as on the robot: a real SlaveNode (not polled: it only answers frames) takes the master's
# frames (SET_MODE, GET_CONFIG) and its replies go back, both ways through the parsers, with TELEMETRY every 20 ms
# keeping the link alive, until the node is ARMED; go() then starts a real goal. The timed tick is the real
# poll() -> _tick() path: only the tick's due time and the link's last-heard time are set between passes, and each
# timing checks that every pass ran the tick in the mode meant (a renamed attribute fails the calibration rather than
# timing something else). Frames are built with messages.Encoder from the protocol's fields only.

_one = bytearray(1)
_TICKS = 1000  # tick passes per timing (the heartbeat goes every 10th: whole periods of it)
_WARM = 200  # tick passes before a timing, checked to write nothing past the stubbed senders
_SENDERS = ("send_speed", "send_heartbeat")  # the link's frame writers in a tick (timed as master_tx_*)
_SPEED_CRAD = 2000  # the wheels at 20 rad/s (0.7 m/s) while a goal is timed


def deliver(parser, data):
    parser.pump(io.BytesIO(data).readinto, _one, 1 << 20, False)


def telemetry(tx, t_ms, speed_crad, counts, mode):
    """A TELEMETRY frame (the protocol's fields: t_ms, setpoints, speeds, counts, duties, mode, flags)."""
    return bytes(tx.encode(M.TELEMETRY, (t_ms & 0x3FFFFFFF, speed_crad, speed_crad, speed_crad, speed_crad,
                                         counts[0], counts[1], 400, 400, mode, 0)))


def _no_send(a=0, b=0, c=0, d=0, e=0, f=0):  # (no *args: the tuple would cost more than the call)
    pass


def capture(uart):
    """The uart's writes from now on, as bytes, until `del uart.write`."""
    sent = []

    def write(data, n=-1):
        sent.append(bytes(data) if n < 0 else bytes(data[:n]))
        return len(data) if n < 0 else n

    uart.write = write
    return sent


class Written:
    """The frames written through `uart` from now on, counted by msg_id, until `del uart.write` (the bytes are not
    kept: kept across ticks they would pin the heap in small pieces)."""

    def __init__(self, uart):
        self.ids = {}
        self._parser = frame.Parser(self._frame, M.SCHEMAS, M.SIZES)
        uart.write = self.write

    def _frame(self, msg_id, seq, flags, body, n):
        self.ids[msg_id] = self.ids.get(msg_id, 0) + 1

    def write(self, data, n=-1):
        if n < 0:
            n = len(data)
        self._parser.feed(data, n)
        return n


class Peer:
    """The master's slave while it boots and arms: a real SlaveNode answering its frames, and TELEMETRY every 20 ms
    with that node's mode."""

    def __init__(self):
        self.uart = Uart()
        self.sent = capture(self.uart)
        self.node = make_node(self.uart)[0]
        self.tx = M.Encoder()
        self.last = None

    def exchange(self, master, master_sent):
        for data in master_sent:
            deliver(self.node.parser, data)
        del master_sent[:]
        now = time.ticks_ms()
        if self.last is None or time.ticks_diff(now, self.last) >= 20:
            self.last = now
            self.sent.append(telemetry(self.tx, now, 0, (0, 0), self.node.mode))
        for data in self.sent:
            deliver(master.link.parser, data)
        del self.sent[:]


class Master:
    """A MasterNode with one controller on a fake UART, and the goals its tick is timed on, planned at once."""

    def __init__(self, mnode, paths, follow, controller):
        import math

        self.mnode = mnode
        self.controller = controller
        self.uart = Uart()
        self.sent = capture(self.uart)  # for the peer, until armed
        node = self.node = mnode.MasterNode(self.uart, time, {"controller": controller})
        node.reraise = True  # an exception in a pass fails the calibration instead of faulting the node
        # a profiled lemniscate, the robot an eighth of the way along it and 5 mm to its left; a point drive, the
        # robot 40 % of the way to a point 1 m ahead
        lem = paths.lemniscate(0.5)
        curve = node.planner.curve(node.pose(), lem, "lemniscate")
        point = node.planner.point(node.pose(), 1.0, 0.0, None)
        i = lem.n // 8
        h = lem.heading(i)
        self.goals = (("curve", curve, (lem.x[i] - 0.005 * math.sin(h), lem.y[i] + 0.005 * math.cos(h), h + 0.02)),
                      ("point", point, (0.4, 0.005, 0.02)))
        for name, goal, _ in self.goals:
            if not isinstance(goal.leg(), follow.DriveLeg):
                raise RuntimeError("master calibration: the %s goal does not start with a drive" % name)

    def arm(self, peer):
        node = self.node
        mnode = self.mnode

        def until(mode, what):
            t0 = time.ticks_ms()
            while node.mode != mode:
                if time.ticks_diff(time.ticks_ms(), t0) > 3000:
                    raise RuntimeError("master calibration: the node never got %s (mode %d, fault %d)"
                                       % (what, node.mode, node.fault))
                node.poll()
                peer.exchange(node, self.sent)

        until(mnode.IDLE, "out of BOOT")
        if node.arm() != M.OK:
            raise RuntimeError("master calibration: arm() refused")
        until(mnode.ARMED, "ARMED")
        del self.uart.write
        self.sent = None

    def place(self, x, y, heading, speed_crad):
        """The robot at (x, y, heading), its wheels at speed_crad as the slave's last TELEMETRY says."""
        node = self.node
        node.odometry.resync()
        deliver(node.link.parser, telemetry(M.Encoder(), time.ticks_ms(), speed_crad, (0, 0), M.ARMED))
        node.odometry.set_pose(x, y, heading)

    def tick_cost(self, what, goal=None):
        """us of one tick pass in the node's present mode (and goal), without the frames it writes (their own
        paths, master_tx_*): the link's senders are stubbed meanwhile, and no frame may go out."""
        node = self.node
        uart = self.uart
        link = node.link
        mode = node.mode
        ticks_us = time.ticks_us
        ticks_ms = time.ticks_ms
        poll = node.poll

        g = goal if goal is not None else _NoGoal()

        def ticks(n, _):
            for _ in range(n):
                node._next = ticks_us()  # due now
                link.heard_ms = ticks_ms()  # the slave just heard (no telemetry comes meanwhile)
                g._stall = 0.0  # the robot stands still while a tick is timed: not a stall to act on
                poll()

        def loop_only(n, _):
            for _ in range(n):
                node._next = ticks_us()
                link.heard_ms = ticks_ms()
                g._stall = 0.0

        leg = goal.leg() if goal is not None else None

        def check(t0, n):
            if node.ticks - t0 != n or node.mode != mode or node.crashes or (goal is not None and (
                    node.goal is not goal or goal.leg() is not leg)):
                raise RuntimeError("master calibration: %s: %d of %d passes ticked, mode %d (meant %d), goal %s"
                                   % (what, node.ticks - t0, n, node.mode, mode,
                                      "kept" if goal is None or node.goal is goal else "lost"))

        for name in _SENDERS:
            setattr(link, name, _no_send)
        try:
            written = Written(uart)
            t0 = node.ticks
            ticks(_WARM, None)
            del uart.write
            check(t0, _WARM)
            if written.ids:
                raise RuntimeError("master calibration: %s: the tick wrote msg %s past the stubbed senders"
                                   % (what, ", ".join("0x%02x" % i for i in written.ids)))
            overruns = node.overruns
            t0 = node.ticks
            t = best(ticks, _TICKS)
            check(t0, _TICKS * REPEAT)
        finally:
            for name in _SENDERS:
                delattr(link, name)
        if node.overruns != overruns:
            raise RuntimeError("master calibration: %s: the tick counted overruns" % what)
        return t - best(loop_only, _TICKS)


class _NoGoal:
    _stall = 0.0


def master_streams(k=40):
    """What the master receives, built before the heap is cut up: k TELEMETRY frames (the wheels forward, then back,
    so that the stream's end joins its start and every frame moves the pose), k HEARTBEATs, and an ACK to SET_MODE
    for each sequence number 0..255."""
    e = M.Encoder()
    tlm = b"".join(telemetry(e, 5000 + 20 * i, _SPEED_CRAD, (100000 + 25 * j, 100000 + 28 * j), M.ARMED)
                   for i, j in ((i, i if i <= k // 2 else k - i) for i in range(k)))
    hb = frames(M.HEARTBEAT, (123456, M.ARMED, 0, 0), k)
    acks = b"".join(bytes(e.encode(M.ACK, (M.SET_MODE, s, M.OK))) for s in range(256))
    return k, tlm, hb, acks


def master_rx(node, out, streams):
    """TELEMETRY, HEARTBEAT and ACK frames handled by the master's link (their bytes taken out: rx_byte)."""
    k, tlm, hb, acks = streams
    link = node.link
    odo = node.odometry
    odo.resync()  # the stream's counts are the reference from its first frame on
    heard, jumps, updates = link.telemetry, odo.jumps, odo.updates
    on_reboot = link._on_reboot
    link._on_reboot = None  # the repeated stream's clock goes back at each repeat: not a reboot to act on here
    try:
        out["master_rx_TELEMETRY"] = pump_cost(link.parser, tlm, k) - len(tlm) // k * out["rx_byte"]
    finally:
        link._on_reboot = on_reboot
    n = 20 * REPEAT * k  # frames pump_cost fed
    if link.telemetry - heard != n or odo.jumps != jumps or odo.updates - updates != n - 1:
        raise RuntimeError("master calibration: TELEMETRY not taken as meant (%d of %d read, %d jumps)"
                           % (link.telemetry - heard, n, odo.jumps - jumps))
    out["master_rx_HEARTBEAT"] = pump_cost(link.parser, hb, k) - len(hb) // k * out["rx_byte"]
    # an ACK answering the request in flight (a SET_MODE), each after its request went out: the master's sequence
    # numbers brought to 0 first (by frames it sends anyway), so that a round of 256 matches acks and ends where it
    # began
    for _ in range(256):
        if link.tx.seq == 0:
            break
        link.send_heartbeat(0, 0, 0, 0)
    nb = len(acks) // 256
    vals = (M.ARMED, 0)
    request = link.request
    flush = link.flush
    pump = link.parser.pump
    one = _one
    empty = io.BytesIO(b"").readinto

    def answered(n, _):
        for _ in range(n):
            readinto = io.BytesIO(acks).readinto
            for i in range(256):
                request(M.SET_MODE, vals)
                flush()
                pump(readinto, one, nb, True)

    def unanswered(n, _):
        for _ in range(n):
            for i in range(256):
                request(M.SET_MODE, vals)
                flush()
                pump(empty, one, nb, True)

    readinto = io.BytesIO(acks).readinto
    for i in range(256):
        request(M.SET_MODE, vals)
        flush()
        pump(readinto, one, nb, True)
        if link.busy():
            raise RuntimeError("master calibration: an ACK did not answer the request it was built for")
    with_ack, bare = best_pair(answered, unanswered, 8)
    out["master_rx_ACK"] = (with_ack - bare) / 256 - nb * out["rx_byte"]
    answered(1, None)  # the last request answered
    if link.busy():
        raise RuntimeError("master calibration: a request is left unanswered")


def packed(make):
    """make() with a collection every 8 KB allocated: the unix port boxes every float, and a lemniscate's planning
    (or a SlaveNode's building) would otherwise strew its live ones over the whole heap, which is collected only
    when full, and leave no block whole for the arrays that follow. (Never timed; the board's floats are not
    boxed.)"""
    threshold = gc.threshold()
    gc.collect()
    gc.threshold(8192)
    try:
        return make()
    finally:
        gc.threshold(threshold)


def master_paths(out, detail):
    """The master_* paths into out (rx_byte, the slave's, already there). One node per controller, each made,
    armed and timed alone, so that the heap around the timings is about as free as around the slave's."""
    from master import follow, paths
    from master import node as mnode

    for controller in follow.FOLLOWERS:
        first = controller == follow.FOLLOWERS[0]
        m = packed(lambda: Master(mnode, paths, follow, controller))
        streams = packed(master_streams) if first else None
        m.arm(packed(Peer))
        node = m.node
        with_host_link(node)  # as the board runs with Wi-Fi: its tick and passes look at the host link
        gc.collect()
        if first:
            link = node.link
            out["master_tx_SET_SPEED"] = call_cost(link.send_speed, (2000, -2000, node.cfg["ttl_ms"]))
            out["master_tx_HEARTBEAT"] = call_cost(link.send_heartbeat, (123456, mnode.ARMED, 0, 0))
            master_rx(node, out, streams)
            streams = None
            m.place(0.0, 0.0, 0.0, 0)
            out["master_tick_idle"] = m.tick_cost("the ARMED tick")
            host_paths(out, node)
            node.oled = status_page()  # idle passes look at the display too (its units are timed apart)

            def passes(n, _):
                for _ in range(n):
                    node.poll()

            node._next = time.ticks_add(time.ticks_us(), 1 << 28)  # the next tick far away: idle passes
            t0 = node.ticks
            out["master_pass_idle"] = best(passes, 5000)
            node.oled = None
            if node.ticks != t0:
                raise RuntimeError("master calibration: an idle pass ran the tick")
        per = []
        for name, goal, (x, y, h) in m.goals:
            if node.go(goal) != M.OK:
                raise RuntimeError("master calibration: go() refused")
            m.place(x, y, h, _SPEED_CRAD)
            c = m.tick_cost("the RUNNING tick (%s, %s)" % (controller, name), goal)
            detail["master_tick_%s_%s" % (controller, name)] = c
            per.append(c)
            node.stop()
        out["master_tick_" + controller] = max(per)  # the dearer drive (a path's): what a tick must fit
        m = node = None


class _Sock:
    """A connected client as lwIP gives it to the board, non-blocking: readinto() has `data` once, then nothing."""

    def __init__(self):
        self.data = None
        self.wrote = 0

    def setblocking(self, flag):
        pass

    def readinto(self, buf):
        d = self.data
        if d is None:
            return None
        self.data = None
        n = len(d)
        for i in range(n):
            buf[i] = d[i]
        return n

    def write(self, data, n=-1):
        self.wrote += 1
        return len(data) if n < 0 else n

    def close(self):
        pass


class _Listener:
    def __init__(self):
        self.waiting = [(_Sock(), None)]

    def ready(self):
        return len(self.waiting) > 0

    def accept(self):
        if not self.waiting:
            raise OSError(11)
        return self.waiting.pop()


def signed(pad, nonce, msg_id, values, seq, counter):
    """The wire bytes of an authenticated frame, as ddr.link's Peer signs them."""
    from common import auth

    n = M.SIZES[msg_id]
    out = bytearray(frame.MAX_WIRE_AUTH)
    struct.pack_into((H.FORMATS.get(msg_id) or M.FORMATS[msg_id]), out, frame.PAYLOAD_AT, *values)
    struct.pack_into("<I", out, frame.PAYLOAD_AT + n, counter)
    flags = frame.FLAG_AUTH
    head = bytes((frame.VERSION << 4 | flags, msg_id, seq, n))
    mac = auth.sign(pad, nonce, head + bytes(out[frame.PAYLOAD_AT:frame.PAYLOAD_AT + n + 4]))
    for i in range(auth.MAC_LEN):
        out[frame.PAYLOAD_AT + n + 4 + i] = mac[i]
    w = frame.encode(msg_id, seq, None, n, M.SCHEMAS[msg_id], out, flags, auth.TRAILER)
    return bytes(out[:w])


def with_host_link(node):
    """node.host: a HostLink with one client connected (streaming nothing), as on a board with Wi-Fi."""
    from common import auth
    from master.host_link import HostLink

    host = HostLink(node, _Listener(), auth.pads(bytes(range(32))), lambda n: bytes(n), 500, None)
    host._accept()
    node.host = host
    return host


def status_page():
    """The OLED page on the display stand-in, as board.oled() builds it (a QuietI2c bus: nothing kept)."""
    from master import oled
    from sim import oled_display as D

    return oled.build(D.SimDisplay, D.QuietI2c())


def host_paths(out, node):
    """The host link's paths (master_host_*) on an ARMED node: a socket read that finds nothing, an HMAC check, a
    frame handled (its bytes and its dispatch, no HMAC), a frame sent (POSE), and a goal planned (GOTO 1 m)."""
    from common import auth
    from master.host_link import HostLink

    pad = auth.pads(bytes(range(32)))
    host = HostLink(node, _Listener(), pad, lambda n: bytes(n), 500, None)
    attached = node.host
    node.host = None  # timed by hand, not through the node's passes
    host._accept()
    c = host.conns[0]
    sock = c.sock

    def reads(n, _):
        for _ in range(n):
            host._read_ms = time.ticks_add(time.ticks_ms(), -1000)
            host._accept_ms = time.ticks_ms()
            host.poll(True)

    out["master_host_read"] = best(reads, 2000)
    hb = signed(pad, bytes(8), M.HEARTBEAT, (0, 0, 0, 0), 1, 1)
    parsed = []
    p = frame.Parser(lambda i, s, f, b, n: parsed.append(bytes(b)), M.SCHEMAS, M.SIZES, True)
    p.feed(hb)
    body = bytearray(parsed[0])
    size = M.SIZES[M.HEARTBEAT]

    def checks(n, _):
        v = c.ver
        for _ in range(n):
            v.last = 0
            v.check(body, size)

    out["master_host_auth"] = best(checks, 500)
    buf = bytearray(frame.MAX_WIRE)
    w = frame.encode(H.STREAM, 7, bytes((0,)), 1, M.SCHEMAS[H.STREAM], buf, 0, 0)
    stream = bytes(buf[:w])
    feed = c.parser.feed

    def handled(n, _):
        for _ in range(n):
            c.last_seq = -1
            feed(stream)

    out["master_host_rx"] = best(handled, 1000)
    send = host._send_pose

    def sends(n, _):
        for _ in range(n):
            send(c)

    out["master_host_tx"] = best(sends, 1000)
    goto = host._goto

    def plans(n, _):
        for _ in range(n):
            if goto((1000, 0, 0, 0)) != M.OK:
                raise RuntimeError("master calibration: GOTO refused")
            node.stop()

    out["master_host_plan"] = best(plans, 50)
    if sock.wrote < 1000:
        raise RuntimeError("master calibration: the host link sent nothing")
    node.host = attached


class _OledNode:
    """What the OLED page reads of the master, every field in use (a goal, the host link): its dearest lines."""

    class _Odometry:
        x = -1.2345  # m
        y = 12.5
        theta = -7.25  # rad

    class _Link:
        mode = M.ARMED
        speed = [-12.34, 49.99]  # rad/s
        frames_lost = 123456
        heard_ms = 0

        def age_ms(self):
            return time.ticks_diff(time.ticks_ms(), self.heard_ms) & 0x1FFF

    class _Host:
        clients = 3
        frames = 98765
        refused = 4321
        controlled = True

    def __init__(self, goal):
        self.clock = time
        self.mode = 3
        self.fault = 8
        self.goal = goal
        self.odometry = self._Odometry()
        self.link = self._Link()
        self._wheels = [-48.76, 50.0]
        self.host = self._Host()


def oled_paths(out, detail):
    """master_oled_line: the OLED status page's dearest LINE unit, one half line (h 0..15: row h // 2, columns
    8 * (h % 2) ..) composed and compared with what the panel shows, all 8 of its cells changed (the text they are
    compared with is cleared first and the page pointed at half h, that setting up timed apart and taken out), each
    of the 16 in detail (master_oled_line_<h>; row 1's right half composes nothing: its line is composed whole with
    the left half); master_oled_draw: a DRAW unit, the 8 cells of a half line blitted into the page buffer;
    master_oled_page: the Python side of one half page sent, I2cPages.show on a bus of Python stubs (the wire, and
    SoftI2C's C, are master_oled_i2c: ddr.cpucal.OLED_PAGE_I2C_US); master_oled_init: the Python side of setting the
    panel up again after a failed transfer (StatusPage's INIT unit)."""
    from master import goal as mgoal
    from master import oled
    from sim import oled_display as D

    bus = D.QuietI2c()
    display = D.SimDisplay(128, 8, bus)  # (one page high, as oled.build makes it)
    pages = oled.I2cPages(bus, display)
    page = oled.StatusPage(display, pages.show, pages.reinit, oled.PERIOD_MS, oled.MOVING_PERIOD_MS)
    node = _OledNode(mgoal.Goal("zigzag", [0, 1, 2, 3, 4, 5]))
    node.goal.i = 3
    text = memoryview(page.text)
    blank = bytes(8)
    unit = page.step
    per = []
    for h in range(oled.HALVES):  # in order: row 1's right half draws the line its left half composed
        cells = text[8 * h:8 * h + 8]

        def cleared(n, _):
            for _ in range(n):
                cells[:] = blank
                page._half = h
                page._due = 0

        def half(n, _):
            for _ in range(n):
                cells[:] = blank
                page._half = h
                page._due = 0
                unit(node)

        t_half, t_clear = best_pair(half, cleared, 400)
        detail["master_oled_line_%d" % h] = t_half - t_clear
        per.append(t_half - t_clear)
    out["master_oled_line"] = max(per)

    def pointed(n, _):
        for _ in range(n):
            page._half = 7
            page._due = 1  # (oled._DRAW_DUE)

    def drawn(n, _):
        for _ in range(n):
            page._half = 7
            page._due = 1
            unit(node)

    t_draw, t_point = best_pair(drawn, pointed, 400)
    out["master_oled_draw"] = t_draw - t_point
    out["master_oled_page"] = call_cost(pages.show, (7,))
    # after a failed transfer: the driver's initialisation, the 64 rows, pages 1-7 cleared (its wire apart:
    # master_oled_init_i2c, ddr.cpucal.OLED_INIT_I2C_US)
    out["master_oled_init"] = call_cost(pages.reinit, ())


def best_pair(f, g, n):
    """best() of f and of g, run by turns: a figure that is the difference of the two is not left to a machine
    that was busy for the one and not the other."""
    tf = tg = 1 << 30
    for _ in range(2 * REPEAT):
        for h in (f, g):
            gc.collect()
            t0 = time.ticks_us()
            h(n, None)
            d = time.ticks_diff(time.ticks_us(), t0)
            if h is f and d < tf:
                tf = d
            elif h is g and d < tg:
                tg = d
    return tf / n, tg / n


def call_cost(f, args, n=2000):
    def run(n, _):
        for _ in range(n):
            f(*args)
    return best(run, n)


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
    detail = {}
    master_paths(unix, detail)
    oled_paths(unix, detail)
    reference(ref)
    print(json.dumps({"ref_us": ref, "unix_us": unix, "detail_us": detail}))


main()
