# The simulated slave board: its firmware (slave.app, unchanged) on simulated pins, motors, encoders and IRQ service.
#
# Each control period: the duty the firmware left on the H-bridge drives both plants in closed form; the angle gives
# exact edge times; edges on pins with an IRQ go through the scheduler model; the callbacks run the firmware's own
# handlers with the pin levels of the moment they read them; then the firmware's loop ticks when the CPU is free.
import math
from bisect import bisect_left, bisect_right

import numpy as np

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
SUBSTEPS = 8  # plant samples per control period for the angle and edge times
_FRACTIONS = [k / SUBSTEPS for k in range(SUBSTEPS + 1)]
START_TICKS = (1 << 30) - 3_000_000  # ticks_us starts 3 s before its wrap, so every run crosses it


def _bits_table(bit_a, bit_b):
    return [((s >> 1) << bit_a) | ((s & 1) << bit_b) for s in range(4)]


class SlaveSim:
    def __init__(self, config=None, motors=None, irq=None, seed=0, noise_rad_s=0.02, coupling=0.0,
                 load=None, start_ticks_us=START_TICKS, link=False, uart_faults=None, store_path=None):
        """link=True runs the whole slave (slave.node: UART commands, watchdog, telemetry) on a simulated UART
        whose host end is `down` (host to slave) and `up` (slave to host); otherwise the velocity loop alone,
        with set_setpoints() standing in for the link."""
        motors = motors or {}
        self.rng = np.random.default_rng(seed)
        self.clock = SimClock(start_ticks_us)
        self.port = GpioPort()
        bank = PwmBank()
        self.encoders = [Encoder(), Encoder()]
        self._tables = [_bits_table(a, b) for a, b in ENC_BITS]
        self._enc_mask = self._tables[0][3] | self._tables[1][3]
        self._set_enc_levels()
        self.enc_pins = [(SimPin(self.port, a), SimPin(self.port, b)) for a, b in ENC_BITS]
        pwms = [SimPWM(bank, SimPin(self.port, bit, SimPin.OUT, 0)) for bit in PWM_BITS]
        dirs = [SimPin(self.port, bit, SimPin.OUT, 0) for bit in DIR_BITS]
        hw = {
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
        base = dict(config or {})
        self.node = None
        if link:
            import os
            import tempfile

            from sim.uart import SimUart, UartLine
            from slave.node import SlaveNode
            from slave.store import Store

            self.down = UartLine(faults=uart_faults, seed=seed + 1)
            self.up = UartLine(seed=seed + 2)
            if store_path is None:
                store_path = os.path.join(tempfile.mkdtemp(prefix="ddr-slave-"), "slave.json")
            self.node = SlaveNode(SimUart(self.clock, self.down, self.up), self.clock,
                                  lambda ov: app.build(hw, dict(base, **ov)), Store(os, store_path))
        else:
            self._loop = app.build(hw, base)
        self.bridges = [HBridge(pwms[w], dirs[w]) for w in range(2)]
        self.plants = [MotorPlant(motors.get(side, DEFAULT_MOTOR), coupling, noise_rad_s, self.rng)
                       for side in ("l", "r")]
        self.load = load  # optional f(t_s) -> (load_l, load_r) in equivalent duty, subtracted from the drive
        self.irq = IrqService(irq)
        self._wired = None
        self._wire_irqs()
        self.ideal_counts = [0, 0]  # what a decoder with no latency and no queue counts: +1 forward, -1 backward
        self.t_us = 0.0  # simulator time of the last firmware tick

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

    def _set_enc_levels(self):
        regs = self.port.regs
        s_l, s_r = self.encoders[0].state(), self.encoders[1].state()
        regs[0] = (regs[0] & ~self._enc_mask) | self._tables[0][s_l] | self._tables[1][s_r]

    def _segment(self, t0, target):
        """Drive both plants from t0 under the present duties until the CPU is free at or after `target`; offers
        the IRQ edges on the way. Returns (t_end, free, samples), samples per wheel as (t_us, theta, t_end,
        theta_end): the last sample lies beyond t_end on the same line, so reads before t_end can use them."""
        irq = self.irq
        horizon = target + irq.service + 1.0
        span = target - t0
        t = [t0 + span * f for f in _FRACTIONS]
        t.append(horizon)
        rel = [(x - t0) * 1e-6 for x in t]
        u = [input_block(b.signed_duty(), p.deadzone) for b, p in zip(self.bridges, self.plants)]
        if self.load is not None:
            ld = self.load(t0 * 1e-6)
            u = [u[0] - ld[0], u[1] - ld[1]]
        thetas = []
        edges = []  # (time, source) with source = 4 * backward + 2 * wheel + channel
        for w in range(2):
            p = self.plants[w]
            _, theta = p.sample(u[w] + p.coupling * u[1 - w], rel)
            thetas.append(theta)
            times, bounds, back, _ = self.encoders[w].irq_edges(t, theta)
            base = 2 * w + 1
            edges.extend(zip(times, [base - (b & 1) + (4 if k else 0) for b, k in zip(bounds, back)]))
        if edges:
            edges.sort()
            k = bisect_right(edges, (target, 8))
            self._offer(edges[:k])
            free = irq.cpu_free_at(target)
            t_end = min(free, horizon)
            self._offer(edges[k:bisect_right(edges, (t_end, 8), k)])
        else:
            free = irq.cpu_free_at(target)
            t_end = min(free, horizon)
        samples = []
        for w in range(2):
            theta_end = self.plants[w].commit((t_end - t0) * 1e-6)
            enc = self.encoders[w]
            enc.level = math.floor(theta_end / enc.step)
            samples.append((t, thetas[w], t_end, theta_end))
        return t_end, free, samples

    def _offer(self, edges):
        """IRQ edges (time order) to the scheduler model; the ideal count takes every one, dropped or not."""
        if not edges:
            return
        ideal = self.ideal_counts
        times, sources = [], []
        for t, src in edges:
            times.append(t)
            sources.append(src)
            ideal[(src >> 1) & 1] += -1 if src >= 4 else 1
        self.irq.offer(times, sources)

    def _callbacks(self, samples, t_end):
        """Run the firmware's handlers for every callback that reads its pins before t_end."""
        reads, srcs = self.irq.pop_due(t_end)
        if not reads:
            return
        st_l = self.encoders[0].states_at(samples[0][0], samples[0][1], reads)
        st_r = self.encoders[1].states_at(samples[1][0], samples[1][1], reads)
        bits_l = self._tables[0]
        bits_r = self._tables[1]
        regs = self.port.regs
        base = regs[0] & ~self._enc_mask
        handlers = self._handlers
        for src, sl, sr in zip(srcs, st_l, st_r):
            handler, pin = handlers[src]
            if handler is None:  # the IRQ was taken off while its callback sat in the queue
                continue
            regs[0] = base | bits_l[sl] | bits_r[sr]
            handler(pin)
        self._set_enc_levels()

    def step(self):
        """Run the firmware up to and including its next control tick; returns the tick's simulator time (us)."""
        loop = self.loop
        t0 = self.t_us
        target = float(self.clock.to_sim_us(loop.next_due()))
        parts = []
        while True:
            t_end, free, samples = self._segment(t0, target)
            parts.append(samples)
            if free <= t_end:
                break
            t0, target = t_end, free  # a GC pause holds the CPU beyond this segment
        if len(parts) == 1:
            samples = [(p[0], p[1]) for p in parts[0]]
        else:  # trim each part at its end so that the pieces join in time order
            samples = []
            for w in range(2):
                ts, th = [], []
                for part in parts:
                    t, theta, t_end_p, theta_end = part[w]
                    n = bisect_left(t, t_end_p)
                    ts += t[:n] + [t_end_p]
                    th += theta[:n] + [theta_end]
                samples.append((ts, th))
        self._callbacks(samples, t_end)
        self.clock.advance_to(math.ceil(t_end))
        self.t_us = t_end
        ticked = self.node.poll() if self.node is not None else loop.poll()
        if not ticked and self.loop is loop:  # (a loop the firmware has just rebuilt is not due yet)
            raise RuntimeError("the firmware's loop did not tick when due")
        if self.loop is not self._wired:
            self._wire_irqs()
        return self.t_us

    def host_write(self, data):
        """Bytes from the host (or master) end onto the line to the slave, now."""
        self.down.send(data, self.clock.now_us)

    def host_read(self):
        """Every byte the slave has sent that has arrived at the host end by now."""
        self.up.deliver(self.clock.now_us)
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
            trace.append((
                (t - t0) * 1e-6, wl.setpoint, wr.setpoint, wl.speed, wr.speed, wl.motor.duty, wr.motor.duty,
                wl.count(), wr.count(), self.plants[0].omega, self.plants[1].omega,
            ))
        return trace
