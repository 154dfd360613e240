# Run under `micropython -X heapsize=N` on the mpy-cross output: the slave's modules load, build and run control
# ticks inside the heap budget (N and its derivation: docs/memory.md).
import gc

gc.collect()
free0 = gc.mem_free()

from sim.hal import GpioPort, PwmBank, SimClock, SimPin, SimPWM
from slave import app, pins as P

clock = SimClock((1 << 30) - 5000000)
port = GpioPort()
bank = PwmBank()
hw = {
    "clock": clock,
    "port": port.regs,
    "addr": 0,
    "enc_l": (SimPin(port, P.ENC_L_A), SimPin(port, P.ENC_L_B), P.ENC_L_A, P.ENC_L_B),
    "enc_r": (SimPin(port, P.ENC_R_A), SimPin(port, P.ENC_R_B), P.ENC_R_A, P.ENC_R_B),
    "pwm_l": SimPWM(bank, SimPin(port, P.PWM_L, SimPin.OUT, 0), freq=P.PWM_FREQ, duty=0),
    "pwm_r": SimPWM(bank, SimPin(port, P.PWM_R, SimPin.OUT, 0), freq=P.PWM_FREQ, duty=0),
    "dir_l": SimPin(port, P.DIR_L, SimPin.OUT, 0),
    "dir_r": SimPin(port, P.DIR_R, SimPin.OUT, 0),
    "hard": P.HARD_IRQ,
}
loop = app.build(hw)
gc.collect()
used_built = free0 - gc.mem_free()
loop.set_setpoints(20.0, -20.0)
ha = hw["enc_l"][0].handler
hr = hw["enc_r"][0].handler
low = gc.mem_free()
for k in range(1, 2001):
    # about 12 counts per tick each way, through the real handlers
    for _ in range(12):
        port.regs[0] = 1 << P.ENC_L_A  # left: A rises with B low, forward
        ha(hw["enc_l"][0])
        port.regs[0] = (1 << P.ENC_R_A) | (1 << P.ENC_R_B)  # right: A rises with B high, backward
        hr(hw["enc_r"][0])
        port.regs[0] = 0
    clock.advance_to(10000 * k)
    assert loop.poll()
    f = gc.mem_free()
    if f < low:
        low = f
w = loop.wheels
assert w[0].speed > 0 and w[1].speed < 0, (w[0].speed, w[1].speed)
assert loop.overruns == 0
gc.collect()
print("heap_slave: ok; %d of %d bytes free at start, %d used once built, %d free after %d ticks"
      % (free0, free0, used_built, gc.mem_free(), loop.ticks))
