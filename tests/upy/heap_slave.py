# Run under `micropython -X heapsize=N` on the mpy-cross output: the whole slave (node, codec, velocity loop) loads,
# builds and runs control ticks with link traffic inside the heap budget (N and its derivation: docs/memory.md).
# argv[1] = "loop": the velocity loop alone, driven directly; "node": the whole slave with its UART link.
import gc
import sys

gc.collect()
free0 = gc.mem_free()
WHOLE = sys.argv[-1] == "node"

import os

import board_fakes as F
from slave import app, pins as P

if WHOLE:
    from common import messages as M
    from slave.node import SlaveNode
    from slave.store import Store


class FakeUart:
    """Bytes queued by the script arrive on the next read; what the node writes is counted and dropped."""

    def __init__(self):
        self.pending = b""
        self.written = 0

    def readinto(self, buf):
        n = min(len(buf), len(self.pending))
        if n == 0:
            return None
        buf[:n] = self.pending[:n]
        self.pending = self.pending[n:]
        return n

    def write(self, data):
        self.written += len(data)
        return len(data)


clock = F.Clock((1 << 30) - 5000000)
regs = F.port()
hw = {
    "clock": clock,
    "port": regs,
    "addr": 0,
    "enc_l": (F.Pin(regs, P.ENC_L_A), F.Pin(regs, P.ENC_L_B), P.ENC_L_A, P.ENC_L_B),
    "enc_r": (F.Pin(regs, P.ENC_R_A), F.Pin(regs, P.ENC_R_B), P.ENC_R_A, P.ENC_R_B),
    "pwm_l": F.PWM(),
    "pwm_r": F.PWM(),
    "dir_l": F.Pin(regs, P.DIR_L),
    "dir_r": F.Pin(regs, P.DIR_R),
    "hard": P.HARD_IRQ,
}
uart = FakeUart()
if WHOLE:
    try:
        os.remove("/tmp/ddr-heap-slave.json")
    except OSError:
        pass
    node = SlaveNode(uart, clock, lambda ov: app.build(hw, ov), Store(os, "/tmp/ddr-heap-slave.json"))
    loop = node.loop
    host = M.Encoder()
    uart.pending = bytes(host.encode(M.SET_MODE, (M.ARMED, 0), 1))  # ACK_REQ: mode changes must ask for an ACK
else:
    loop = app.build(hw)
    loop.set_setpoints(20.0, -20.0)
gc.collect()
used_built = free0 - gc.mem_free()
ha = hw["enc_l"][0].handler
hr = hw["enc_r"][0].handler
low = gc.mem_free()
for k in range(1, 2001):
    # about 12 counts per tick each way, through the real handlers
    for _ in range(12):
        regs[0] = 1 << P.ENC_L_A  # left: A rises with B low, forward
        ha(hw["enc_l"][0])
        regs[0] = (1 << P.ENC_R_A) | (1 << P.ENC_R_B)  # right: A rises with B high, backward
        hr(hw["enc_r"][0])
        regs[0] = 0
    clock.advance_to(10000 * k)
    if WHOLE:
        if k % 5 == 0:  # a master's 20 Hz refresh
            uart.pending += bytes(host.encode(M.SET_SPEED, (2000, -2000, 300)))
        assert node.poll()
    else:
        assert loop.poll()
    f = gc.mem_free()
    if f < low:
        low = f
w = loop.wheels
assert w[0].speed > 0 and w[1].speed < 0, (w[0].speed, w[1].speed)
assert loop.overruns == 0
assert not WHOLE or (node.mode == M.ARMED and uart.written > 1000 * 20)
gc.collect()
print("heap_slave %s: ok; %d bytes free at start, %d used once built, %d free after %d ticks"
      % ("node" if WHOLE else "loop", free0, used_built, gc.mem_free(), loop.ticks))
