# The simulated slave board: its firmware (slave.app, unchanged) on simulated pins, motors, encoders and IRQ service.
#
# Each control period: the duty the firmware left on the H-bridge drives both plants in closed form; the angle gives
# exact edge times; edges on pins with an IRQ go through the scheduler model; the callbacks run the firmware's own
# handlers with the pin levels of the moment they read them; then the firmware's loop ticks when the CPU is free.
import numpy as np

from sim.encoder import Encoder
from sim.hal import GpioPort, HBridge, PwmBank, SimClock, SimPin, SimPWM
from sim.irq import IrqService
from sim.plant import DEFAULT_MOTOR, MotorPlant, input_block
from sim.trace import Trace
from slave import app

# Pin map of firmware/slave/board.py (the simulator wires the same GPIO numbers).
ENC_BITS = ((4, 5), (12, 14))  # (A, B) per wheel
PWM_BITS = (13, 15)
DIR_BITS = (0, 2)
SUBSTEPS = 8  # plant samples per control period for the angle and edge times
START_TICKS = (1 << 30) - 3_000_000  # ticks_us starts 3 s before its wrap, so every run crosses it


def _bits_table(bit_a, bit_b):
    return np.array([((s >> 1) << bit_a) | ((s & 1) << bit_b) for s in range(4)], dtype=np.int64)


class SlaveSim:
    def __init__(self, config=None, motors=None, irq=None, seed=0, noise_rad_s=0.02, coupling=0.0,
                 load=None, start_ticks_us=START_TICKS):
        motors = motors or {}
        self.rng = np.random.default_rng(seed)
        self.clock = SimClock(start_ticks_us)
        self.port = GpioPort()
        bank = PwmBank()
        self.encoders = [Encoder(), Encoder()]
        self._tables = [_bits_table(a, b) for a, b in ENC_BITS]
        self._enc_mask = 0
        for w in range(2):
            self._enc_mask |= int(self._tables[w][3])
        self._set_enc_levels(self.encoders[0].state(), self.encoders[1].state())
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
            "hard": False,
        }
        self.loop = app.build(hw, config)
        self.bridges = [HBridge(pwms[w], dirs[w]) for w in range(2)]
        self.plants = [MotorPlant(motors.get(side, DEFAULT_MOTOR), coupling, noise_rad_s, self.rng)
                       for side in ("l", "r")]
        self.load = load  # optional f(t_s) -> (load_l, load_r) in equivalent duty, opposing the drive
        self.irq = IrqService(irq)
        # IRQ sources in the order the firmware registered them: source id = wheel * 2 + channel
        self._handlers = []
        self._triggers = np.zeros((4, 2), dtype=bool)  # [source, rising?] -> raises an IRQ
        for w in range(2):
            for ch in range(2):
                pin = self.enc_pins[w][ch]
                self._handlers.append((pin.handler, pin))
                self._triggers[w * 2 + ch, 1] = bool(pin.trigger & SimPin.IRQ_RISING)
                self._triggers[w * 2 + ch, 0] = bool(pin.trigger & SimPin.IRQ_FALLING)
        self.ideal_counts = [0, 0]  # what a decoder with no latency and no queue would count, per wheel
        self.t_us = 0.0  # simulator time of the last firmware tick

    def _set_enc_levels(self, s_l, s_r):
        regs = self.port.regs
        regs[0] = (regs[0] & ~self._enc_mask) | int(self._tables[0][s_l]) | int(self._tables[1][s_r])

    def _drive(self, t0, t1):
        """Advance both plants from t0 to t1 (us) under the present H-bridge duties; offer the IRQ edges."""
        n = SUBSTEPS
        h = (t1 - t0) / n
        t = t0 + h * np.arange(n + 1)
        u = [input_block(b.signed_duty(), p.deadzone) for b, p in zip(self.bridges, self.plants)]
        if self.load is not None:
            ld = self.load(t0 * 1e-6)
            u = [u[w] - ld[w] for w in range(2)]
        segs = []
        all_t = []
        all_src = []
        for w in range(2):
            p = self.plants[w]
            uin = u[w] + p.coupling * u[1 - w]
            _, theta = p.advance(uin, h, n)
            enc = self.encoders[w]
            start_state = enc.state()
            times, states, channel, direction = enc.edges(t, theta)
            segs.append((times, states, start_state))
            if times.size:
                level = np.where(channel == 0, states >> 1, states & 1)  # the changed channel's new level
                src = w * 2 + channel
                raises = self._triggers[src, level]
                self.ideal_counts[w] += int(direction[raises].sum())
                all_t.append(times[raises])
                all_src.append(src[raises])
        if all_t:
            tt = np.concatenate(all_t)
            ss = np.concatenate(all_src)
            if len(all_t) > 1:
                order = np.argsort(tt, kind="stable")
                tt = tt[order]
                ss = ss[order]
            self.irq.offer(tt.tolist(), ss.tolist())
        return segs

    def _callbacks(self, segs, t_end):
        """Run the firmware's handlers for every callback that reads its pins before t_end."""
        due = self.irq.pop_due(t_end)
        if not due:
            return
        reads = np.array([r for r, _ in due])
        st = []
        for times, states, start_state in segs:
            if times.size == 0:
                st.append(np.full(reads.size, start_state, dtype=np.int64))
                continue
            idx = np.searchsorted(times, reads, side="right")
            st.append(np.where(idx == 0, start_state, states[np.maximum(idx - 1, 0)]))
        bits = (self._tables[0][st[0]] | self._tables[1][st[1]]).tolist()
        regs = self.port.regs
        base = regs[0] & ~self._enc_mask
        handlers = self._handlers
        for (_, src), b in zip(due, bits):
            handler, pin = handlers[src]
            regs[0] = base | b
            handler(pin)
        self._set_enc_levels(self.encoders[0].state(), self.encoders[1].state())

    def step(self):
        """Run the firmware up to and including its next control tick; returns the tick's simulator time (us)."""
        loop = self.loop
        t0 = self.t_us
        due = float(self.clock.to_sim_us(loop.next_due()))
        segs = self._drive(t0, due)
        t1 = due
        free = self.irq.cpu_free_at(due)
        while free > t1:  # the CPU is busy with a callback or a GC pause: the tick starts late
            more = self._drive(t1, free)
            segs = [(np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]]), a[2]) for a, b in zip(segs, more)]
            t1 = free
            free = self.irq.cpu_free_at(t1)
        self._callbacks(segs, t1)
        self.clock.advance_to(int(t1))
        self.t_us = float(int(t1))
        if not loop.poll():
            raise RuntimeError("the firmware's loop did not tick when due")
        return self.t_us

    def set_setpoints(self, left, right):
        self.loop.set_setpoints(left, right)

    def counts_lost(self):
        """|ideal - decoded| per wheel, in counts of the decode mode."""
        return [abs(self.ideal_counts[w] - self.loop.wheels[w].decoder.count) for w in range(2)]

    def run(self, duration_s, setpoints, trace=None):
        """setpoints(t_s) -> (left, right) rad/s, applied before each tick. Records one row per tick."""
        trace = trace if trace is not None else Trace()
        wheels = self.loop.wheels
        end = self.t_us + duration_s * 1e6
        t0 = self.t_us
        while self.t_us < end:
            sp = setpoints((self.t_us - t0) * 1e-6)
            self.set_setpoints(sp[0], sp[1])
            t = self.step()
            wl, wr = wheels
            trace.append((
                (t - t0) * 1e-6, wl.setpoint, wr.setpoint, wl.speed, wr.speed, wl.motor.duty, wr.motor.duty,
                wl.count(), wr.count(), self.plants[0].omega, self.plants[1].omega,
            ))
        return trace
