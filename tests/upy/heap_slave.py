# Run under `micropython -X heapsize=N` on the mpy-cross output: the slave's modules load, build and run control
# ticks inside the heap budget (N and its derivation: docs/memory.md).
import gc

gc.collect()
free0 = gc.mem_free()

from sim.hal import GpioPort, PwmBank, SimClock, SimPin, SimPWM
from slave import app

clock = SimClock((1 << 30) - 5000000)
port = GpioPort()
bank = PwmBank()
hw = {
    "clock": clock,
    "port": port.regs,
    "addr": 0,
    "enc_l": (SimPin(port, 4), SimPin(port, 5), 4, 5),
    "enc_r": (SimPin(port, 12), SimPin(port, 14), 12, 14),
    "pwm_l": SimPWM(bank, SimPin(port, 13, SimPin.OUT, 0), freq=1000, duty=0),
    "pwm_r": SimPWM(bank, SimPin(port, 15, SimPin.OUT, 0), freq=1000, duty=0),
    "dir_l": SimPin(port, 0, SimPin.OUT, 0),
    "dir_r": SimPin(port, 2, SimPin.OUT, 0),
    "hard": False,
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
        port.regs[0] = 1 << 4
        ha(hw["enc_l"][0])
        port.regs[0] = 0
        port.regs[0] = (1 << 12) | (1 << 14)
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
