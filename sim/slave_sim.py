# The simulated slave board: its firmware (slave.app / slave.node, unchanged) on simulated pins, motors, encoders,
# IRQ service and one CPU, pass by pass as the board's main loop runs it.
#
# The main loop polls back to back. Each pass the firmware runs (at the pass's start time, which is what its clock
# reads) costs its calibrated board time (sim/cpu.py): what it did is read off the fakes (bytes read, frames
# handled, frames written, a tick, a settings write). Callbacks take the CPU first, so a pass ends later when edges
# come in; the duty the pass wrote reaches the motor when its work is done. Passes that can only find nothing to
# do (before the link guard with no byte waiting, or inside it) are fast-forwarded without calling the firmware;
# exact_passes=True runs every one instead (tests show both agree). docs/cpu.md and docs/simulator.md have it all.
import math
import os
from bisect import bisect_left, bisect_right

import numpy as np

from common import messages as M
from sim.cpu import CpuAccount, board_costs
from sim.encoder import Encoder
from sim.hal import GpioPort, HBridge, PwmBank, SimClock, SimPin, SimPWM
from sim.irq import IrqService
from sim.plant import DEFAULT_MOTOR, MotorPlant, input_block
from sim.trace import Trace
from slave import app, pins

# The board's own pin map (slave.pins): the simulator wires the same GPIO numbers.
ENC_BITS = ((pins.ENC_L_A, pins.ENC_L_B), (pins.ENC_R_A, pins.ENC_R_B))  # (A, B) per wheel
PWM_BITS = (pins.PWM_L, pins.PWM_R)
DIR_BITS = (pins.DIR_L, pins.DIR_R)
SUBSTEPS = 8  # plant samples per chunk for the angle and edge times
_FRACTIONS = [k / SUBSTEPS for k in range(SUBSTEPS + 1)]
START_TICKS = (1 << 30) - 3_000_000  # ticks_us starts 3 s before its wrap, so every run crosses it
BOOT_US = 600000.0  # reset to main loop: ROM boot, MicroPython start, imports from ROMFS (an estimate: docs/cpu.md)
STARVED_US = 500000.0  # a pass that cannot finish within this is a board livelocked by its callbacks


class Starved(RuntimeError):
    """The callbacks take the whole CPU: the main loop (and with it the control tick) never runs again."""


# what each message costs the slave's CPU, by the calibration's path names
_TX_PATH = {M.TELEMETRY: "telemetry", M.HEARTBEAT: "heartbeat", M.LINK_STATS: "link_stats", M.ACK: "tx_ACK",
            M.ERROR: "tx_ERROR", M.GAINS: "tx_GAINS", M.CONFIG: "tx_CONFIG"}
_RX_PATH = {M.SET_SPEED: "rx_SET_SPEED", M.SET_DUTY: "rx_SET_SPEED", M.HEARTBEAT: "rx_HEARTBEAT",
            M.SET_MODE: "rx_SET_MODE", M.ESTOP: "rx_ESTOP", M.GET_GAINS: "rx_GET_GAINS", M.GET_CONFIG: "rx_GET_CONFIG",
            M.SET_GAINS: "rx_SET_GAINS", M.SET_CONFIG: "rx_SET_CONFIG"}


def _bits_table(bit_a, bit_b):
    return [((s >> 1) << bit_a) | ((s & 1) << bit_b) for s in range(4)]


class CountingFs:
    """The os calls the settings store makes, counted: each rename is one settings write on the board's flash."""

    def __init__(self):
        self.saves = 0

    def remove(self, path):
        os.remove(path)

    def rename(self, a, b):
        self.saves += 1
        os.rename(a, b)


class SlaveSim:
    def __init__(self, config=None, motors=None, irq=None, seed=0, noise_rad_s=0.02, coupling=0.0,
                 load=None, start_ticks_us=START_TICKS, link=False, uart_faults=None, store_path=None,
                 cpu="central", cpu_factor=1.0, exact_passes=False):
        """link=True runs the whole slave (slave.node: UART commands, watchdog, telemetry) on a simulated UART
        whose host end is `down` (host to slave) and `up` (slave to host); otherwise the velocity loop alone,
        with set_setpoints() standing in for the link. cpu: "central" or "pessimistic" end of the CPU calibration,
        scaled by cpu_factor."""
        motors = motors or {}
        self.rng = np.random.default_rng(seed)
        self.clock = SimClock(start_ticks_us)
        self.port = GpioPort()
        bank = PwmBank()
        self.encoders = [Encoder(), Encoder()]
        self._tables = [_bits_table(a, b) for a, b in ENC_BITS]
        self._enc_mask = self._tables[0][3] | self._tables[1][3]
        self.enc_pins = [(SimPin(self.port, a), SimPin(self.port, b)) for a, b in ENC_BITS]
        pwms = [SimPWM(bank, SimPin(self.port, bit, SimPin.OUT, 0)) for bit in PWM_BITS]
        dirs = [SimPin(self.port, bit, SimPin.OUT, 0) for bit in DIR_BITS]
        self._hw = {
            "clock": self.clock,
            "port": self.port.regs,
            "addr": 0,
            "enc_l": self.enc_pins[0] + ENC_BITS[0],
            "enc_r": self.enc_pins[1] + ENC_BITS[1],
            "pwm_l": pwms[0],
            "pwm_r": pwms[1],
            "dir_l": dirs[0],
            "dir_r": dirs[1],
            "hard": pins.HARD_IRQ,
        }
        self._base_config = dict(config or {})
        self.costs = board_costs(cpu, cpu_factor)
        self.cpu = CpuAccount(self.costs)
        self.exact_passes = exact_passes
        self.node = None
        self.uart = None
        self.fs = None
        self._tmpdir = None
        if link:
            import tempfile

            from sim.uart import UartLine

            self.down = UartLine(faults=uart_faults, seed=seed + 1, fifo=16)  # the board's RX: bursts of 16
            self.up = UartLine(seed=seed + 2)
            if store_path is None:  # a fresh folder, removed at close() or when this object goes (or the process)
                self._tmpdir = tempfile.TemporaryDirectory(prefix="ddr-slave-")
                store_path = os.path.join(self._tmpdir.name, "slave.json")
            self.store_path = store_path
            self._boot_node()
        else:
            self._loop = app.build(self._hw, self._base_config)
        self.bridges = [HBridge(pwms[w], dirs[w]) for w in range(2)]
        self.plants = [MotorPlant(motors.get(side, DEFAULT_MOTOR), coupling, noise_rad_s, self.rng)
                       for side in ("l", "r")]
        self.load = load  # optional f(t_s) -> (load_l, load_r) in equivalent duty, subtracted from the drive
        irq = dict(irq or {})
        self._fixed_service = "service_us" in irq
        self.irq = IrqService(irq)
        self.ideal_counts = [0, 0]  # what a decoder with no latency and no queue counts: +1 forward, -1 backward
        self.t_us = 0.0  # simulator time at which the next main-loop pass starts
        self.last_tick_us = 0.0  # start of the last pass that ran the control tick
        self._u = [0.0, 0.0]  # signed duty on each motor now
        self._smp = [([0.0], [0.0]), ([0.0], [0.0])]  # angle samples (t_us, theta) per wheel, for pin levels
        self._wired = None
        self._wire_irqs()
        self._new_chunk(0.0)
        self._busy0 = 0.0
        self.resets = 0
        # what is known of the line to the slave ends here: a co-simulated master may still send from then on, so
        # idle passes are not fast-forwarded beyond it (sim/robot_sim.py)
        self.horizon_us = float("inf")

    # the firmware ------------------------------------------------------------------------------------------------

    def _boot_node(self):
        from sim.uart import SimUart
        from slave.node import SlaveNode
        from slave.store import Store

        self.uart = SimUart(self.clock, self.down, self.up)
        self.fs = CountingFs()
        base = self._base_config
        hw = self._hw
        self.node = SlaveNode(self.uart, self.clock, lambda ov: app.build(hw, dict(base, **ov)),
                              Store(self.fs, self.store_path))
        self._frames = []
        parser = self.node.parser
        handle = parser.on_frame

        def counted(msg_id, seq, flags, body, n):
            self._frames.append(msg_id)
            handle(msg_id, seq, flags, body, n)

        parser.on_frame = counted
        from slave import node as node_mod

        self._guard_us = node_mod.LINK_GUARD_US

    @property
    def loop(self):
        return self.node.loop if self.node is not None else self._loop

    def _wire_irqs(self):
        """Read the IRQs the firmware registered on the pins (again whenever it rebuilt its loop).
        Source id = 4 * backward + 2 * wheel + channel; the direction rides along only so that counts_lost can
        leave out callbacks still queued."""
        self._wired = self.loop
        for w in range(2):
            self.encoders[w].set_triggers({ch: self.enc_pins[w][ch].trigger for ch in range(2)})
        self._handlers = []
        for src in range(8):
            pin = self.enc_pins[(src >> 1) & 1][src & 1]
            self._handlers.append((pin.handler, pin))

    def _set_service(self):
        """Callback CPU time for the decode mode and path the firmware is on (the hint skips the pin read)."""
        if self._fixed_service:
            return
        wheels = self.loop.wheels
        path = "hinted" if wheels[0].decoder.hint and wheels[1].decoder.hint else "channels"
        self.irq.set_service(self.costs["callback_x%d_%s" % (wheels[0].decoder.mode, path)])

    # the motors and the edges they make --------------------------------------------------------------------------

    def _new_chunk(self, t0):
        """Sample both plants under the present duties from t0 (where they are committed) to one loop period
        ahead, and list the IRQ edges on the way; they are offered to the scheduler model as time reaches them."""
        t1 = t0 + self.loop.period_us + 2000.0
        t = [t0 + (t1 - t0) * f for f in _FRACTIONS]
        rel = [(x - t0) * 1e-6 for x in t]
        u = [input_block(self._u[w], self.plants[w].deadzone) for w in range(2)]
        if self.load is not None:
            ld = self.load(t0 * 1e-6)
            u = [u[0] - ld[0], u[1] - ld[1]]
        edges = []  # (time, source) with source = 4 * backward + 2 * wheel + channel
        self._omega = []
        for w in range(2):
            p = self.plants[w]
            omega, theta = p.sample(u[w] + p.coupling * u[1 - w], rel)
            self._omega.append((t, omega))
            times, bounds, back, _ = self.encoders[w].irq_edges(t, theta)
            base = 2 * w + 1
            edges.extend(zip(times, [base - (b & 1) + (4 if k else 0) for b, k in zip(bounds, back)]))
            ts, ths = self._smp[w]
            cut = bisect_left(ts, t0)
            keep = max(0, cut - SUBSTEPS)  # the last chunk stays for reads still to come
            self._smp[w] = (ts[keep:cut] + t, ths[keep:cut] + theta)
        edges.sort()
        self._edges = edges
        self._edge_i = 0
        self._chunk = (t0, t1)

    def _commit(self, tc):
        t0 = self._chunk[0]
        for w in range(2):
            theta = self.plants[w].commit((tc - t0) * 1e-6)
            enc = self.encoders[w]
            enc.level = math.floor(theta / enc.step)

    def _offer_until(self, t):
        """Every edge up to t into the IRQ model (the ideal count takes every one, dropped or not)."""
        while True:
            t0, t1 = self._chunk
            edges = self._edges
            i = self._edge_i
            j = len(edges) if t >= t1 else bisect_right(edges, (t, 8), i)
            if j > i:
                ideal = self.ideal_counts
                times, sources = [], []
                for et, src in edges[i:j]:
                    times.append(et)
                    sources.append(src)
                    ideal[(src >> 1) & 1] += -1 if src >= 4 else 1
                self.irq.offer(times, sources)
                self._edge_i = j
            if t < t1:
                return
            self._commit(t1)
            self._new_chunk(t1)

    def _restart_chunk(self, t):
        """The duties or the IRQs changed at t (edges up to t are offered): the motion from t on is new."""
        self._offer_until(t)
        self._commit(t)
        self._u = [b.signed_duty() for b in self.bridges]
        if self.loop is not self._wired:
            self._wire_irqs()
        self._new_chunk(t)

    def _finish(self, t, work):
        """When `work` us of main-loop CPU starting at t is done, callbacks and GC taking theirs first."""
        if work > STARVED_US:
            raise Starved("one pass of the slave's main loop needs %.1f s of CPU at t = %.3f s" % (work * 1e-6, t * 1e-6))
        end = t + work
        while True:
            self._offer_until(min(end, t + 2 * STARVED_US))
            done = self.irq.main_finish(t, work)
            if done <= end and done <= t + 2 * STARVED_US:
                return done
            if done - t > STARVED_US:
                raise Starved("the slave's main loop got no CPU for %.1f s at t = %.3f s: the encoder callbacks "
                              "take all of it (%d dropped)" % ((done - t) * 1e-6, t * 1e-6, self.irq.dropped))
            end = done

    def _run_callbacks(self, t):
        """Run the firmware's handlers of every callback that reads its pins before t, then set the pin levels
        of t (what the firmware reads if it looks)."""
        reads, srcs = self.irq.pop_due(t)
        regs = self.port.regs
        base = regs[0] & ~self._enc_mask
        bits_l = self._tables[0]
        bits_r = self._tables[1]
        if reads:
            st_l = self.encoders[0].states_at(self._smp[0][0], self._smp[0][1], reads)
            st_r = self.encoders[1].states_at(self._smp[1][0], self._smp[1][1], reads)
            handlers = self._handlers
            for src, sl, sr in zip(srcs, st_l, st_r):
                handler, pin = handlers[src]
                if handler is None:  # the IRQ was taken off while its callback sat in the queue
                    continue
                regs[0] = base | bits_l[sl] | bits_r[sr]
                handler(pin)
        sl = self.encoders[0].states_at(self._smp[0][0], self._smp[0][1], [t])[0]
        sr = self.encoders[1].states_at(self._smp[1][0], self._smp[1][1], [t])[0]
        regs[0] = base | bits_l[sl] | bits_r[sr]

    # the main loop -----------------------------------------------------------------------------------------------

    def _idle_until(self, t, due):
        """If the passes from t on can only find nothing to do: (until when, board us per pass); else None."""
        if self.node is None:
            return due, self.costs["pass_guard"]  # the loop alone: a pass that is not due does nothing
        if due - t < self._guard_us:
            return due, self.costs["pass_guard"]
        arrive = self.down.next_arrival()
        if arrive <= t:
            return None
        until = min(due - self._guard_us, arrive, self.horizon_us)
        if until <= t:
            return None
        return until, self.costs["pass_idle"]

    def _pass(self):
        """One main-loop pass (or a run of idle ones); returns True when it ran the control tick."""
        t = self.t_us
        if [b.signed_duty() for b in self.bridges] != self._u:  # set from outside between steps
            self._restart_chunk(t)
        loop = self.loop
        due = float(self.clock.to_sim_us(loop.next_due()))
        cpu = self.cpu
        if t < due and not self.exact_passes:
            idle = self._idle_until(t, due)
            if idle is not None:
                until, per = idle
                self._offer_until(until)
                k = max(1, math.ceil(self.irq.main_work(t, until) / per - 1e-9))
                cpu.passes += k
                self.t_us = self._finish(t, k * per)
                return False
        self._set_service()
        self._offer_until(t)
        self._run_callbacks(t)
        self.clock.advance_to(max(self.clock.now_us, math.ceil(t)))
        uart = self.uart
        if uart is not None:
            uart.reads = uart.bytes_in = 0
            uart.writes.clear()
            self._frames.clear()
            rejected = self.node.parser.rejected()
            saves = self.fs.saves
            ticked = self.node.poll()
        else:
            ticked = loop.poll()
        cpu.passes += 1
        cpu.polled += 1
        c = cpu.charge
        # the work before the pass's duty write (a tick's own), and the rest (what a tick pass sends after it)
        rest = 0.0
        if ticked:
            before = c("tick")
        elif uart is not None and uart.bytes_in:
            before = c("pass_idle")  # a pass that read something: all of it is work
        else:
            before = self.costs["pass_idle" if uart is not None and uart.reads else "pass_guard"]
        if uart is not None:
            if uart.bytes_in:
                rest += c("rx_byte", uart.bytes_in)
            for msg_id in self._frames:
                rest += c(_RX_PATH.get(msg_id, "rx_SET_MODE"))
            bad = self.node.parser.rejected() - rejected
            if bad:
                rest += c("rx_rejected", bad)
            for msg_id in uart.writes:
                rest += c(_TX_PATH.get(msg_id, "tx_ACK"))
            if self.fs.saves > saves:
                rest += c("store_save", self.fs.saves - saves)
            if uart.wait_us:
                rest += uart.wait_us  # readinto waiting for a gap: the main loop is held, callbacks still run
                uart.wait_us = 0.0
        if not ticked:  # outside a tick everything the pass did comes before its duty write (ESTOP, FAILSAFE)
            before += rest
            rest = 0.0
        t_duty = self._finish(t, before)
        changed = [b.signed_duty() for b in self.bridges] != self._u or self.loop is not self._wired
        if changed:
            self._restart_chunk(t_duty)
        self.t_us = self._finish(t_duty, rest) if rest else t_duty
        if ticked:
            self.last_tick_us = t
        elif t >= due and self.loop is loop:  # (a loop the firmware has just rebuilt is not due yet)
            raise RuntimeError("the firmware's loop did not tick when due")
        return ticked

    def run_until(self, t_us, horizon_us=float("inf")):
        """Main-loop passes until the next one would start at or after t_us, none fast-forwarded beyond
        horizon_us. Returns the ticks run."""
        self.horizon_us = horizon_us
        ticks = 0
        try:
            while self.t_us < t_us:
                if self._pass():
                    ticks += 1
        finally:
            self.horizon_us = float("inf")
        return ticks

    def wheel_angles(self, t):
        """The wheels' true angles (rad) at t, within the present chunk (linear between its samples)."""
        out = []
        for ts, th in self._smp:
            j = min(max(bisect_left(ts, t), 1), len(ts) - 1)
            a = (t - ts[j - 1]) / (ts[j] - ts[j - 1]) if ts[j] > ts[j - 1] else 1.0
            out.append(th[j - 1] + (th[j] - th[j - 1]) * a)
        return out

    def step(self):
        """Run main-loop passes up to and including the next control tick; returns the tick's time (us)."""
        while not self._pass():
            pass
        return self.last_tick_us

    def true_speeds(self, t):
        """The wheels' true speeds (rad/s) at t, within the present chunk (linear between its samples)."""
        out = []
        for ts, om in self._omega:
            j = min(max(bisect_left(ts, t), 1), len(ts) - 1)
            a = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
            out.append(om[j - 1] + (om[j] - om[j - 1]) * a)
        return out

    def cpu_report(self):
        """Since the last cpu_reset(): board CPU load and where it went (percent of the elapsed time)."""
        elapsed = self.t_us - self.cpu.t0
        cb = self.irq.busy_us - self._busy0
        main = self.cpu.main_load_us()
        out = {"elapsed_s": elapsed * 1e-6, "callbacks_percent": 100.0 * cb / elapsed if elapsed else 0.0,
               "main_percent": 100.0 * main / elapsed if elapsed else 0.0, "passes": self.cpu.passes,
               "polled": self.cpu.polled}
        out["load_percent"] = out["callbacks_percent"] + out["main_percent"]
        out["by_path_percent"] = {k: 100.0 * v / elapsed for k, v in sorted(self.cpu.main_us.items())} if elapsed else {}
        return out

    def cpu_reset(self):
        self.cpu.reset(self.t_us)
        self._busy0 = self.irq.busy_us

    def reset(self, boot_us=BOOT_US):
        """The slave resets now (brown-out, the reset button): the motors stop (PWM and pins at their reset
        levels), the line to the master carries the boot garbage, bytes from the master are lost while the board
        boots (the REPL has UART0 until main.py takes it: the firmware's Ctrl-C is off by then, board.py), and
        after boot_us the firmware starts again from its settings file. The next step() runs from then on."""
        if self.node is None:
            raise ValueError("reset() needs the whole slave (link=True)")
        t = self.t_us
        for pin in (p for pair in self.enc_pins for p in pair):
            pin.irq(handler=None)
        for b in self.bridges:
            b.pwm.duty(0)
            b.in1.value(0)
        self._restart_chunk(t)
        self.up.boot_garbage(t)
        end = t + boot_us
        self._offer_until(end)
        self.irq.pop_due(end)  # no handler is registered while the board boots
        self.down.deliver(end)
        self.down.take(self.down.waiting())  # what arrived during the boot went to the REPL
        self.t_us = end
        self.clock.advance_to(max(self.clock.now_us, math.ceil(end)))
        self._boot_node()
        self._restart_chunk(end)
        self.resets += 1

    def close(self):
        """The temporary settings folder this slave made (none when given a store_path) is removed."""
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    # the host end ------------------------------------------------------------------------------------------------

    def host_write(self, data):
        """Bytes from the host (or master) end onto the line to the slave, now."""
        self.down.send(data, self.t_us)

    def host_read(self):
        """Every byte the slave has sent that has arrived at the host end by now."""
        self.up.deliver(self.t_us)
        return self.up.take(self.up.waiting())

    def hold_duties(self, left, right):
        """Open loop: the PI stays out and the motors keep these duties (the decoder and estimator still run)."""
        for wheel, duty in zip(self.loop.wheels, (left, right)):
            wheel.enabled = False
            wheel.motor.set_duty(duty)

    def set_setpoints(self, left, right):
        self.loop.set_setpoints(left, right)

    def counts_lost(self):
        """|ideal - decoded| per wheel, in counts of the decode mode, leaving out edges whose callback is queued."""
        queued = [0, 0]
        for _, src in self.irq.pending():
            queued[(src >> 1) & 1] += -1 if src >= 4 else 1
        return [abs(self.ideal_counts[w] - queued[w] - self.loop.wheels[w].decoder.count) for w in range(2)]

    def run(self, duration_s, setpoints=None, trace=None, duties=None):
        """setpoints(t_s) -> (left, right) rad/s, applied before each tick; or duties(t_s) -> (left, right), open
        loop, set at each tick as the firmware would. Records one row per tick, as telemetry does: the speeds
        measured at the tick and the duty applied from it on (closed loop: the PI's output of that tick)."""
        trace = trace if trace is not None else Trace()
        wheels = self.loop.wheels
        end = self.t_us + duration_s * 1e6
        t0 = self.t_us
        if duties is not None:
            d = duties(0.0)
            self.hold_duties(d[0], d[1])
        while self.t_us < end:
            if duties is None and setpoints is not None:
                sp = setpoints((self.t_us - t0) * 1e-6)
                self.set_setpoints(sp[0], sp[1])
            t = self.step()
            if duties is not None:
                d = duties((t - t0) * 1e-6)
                self.hold_duties(d[0], d[1])
            wl, wr = wheels
            true = self.true_speeds(t)
            trace.append((
                (t - t0) * 1e-6, wl.setpoint, wr.setpoint, wl.speed, wr.speed, wl.motor.duty, wr.motor.duty,
                wl.count(), wr.count(), true[0], true[1],
            ))
        return trace
