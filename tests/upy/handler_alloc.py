# Run under the MicroPython unix port: every encoder handler path runs with the heap locked (any allocation raises).
import micropython

from sim.hal import GpioPort, SimPin
from slave.quadrature import X1, X2, X4, QuadratureDecoder
from array import array

FORWARD = (0, 2, 3, 1)


def exercise(mode):
    port = GpioPort()
    pa = SimPin(port, 4)
    pb = SimPin(port, 5)
    dec = QuadratureDecoder(pa, pb, port.regs, 0, 4, 5, mode, False)
    # port values for a forward cycle, a backward cycle, and a skipped state (impossible transition)
    seq = array("i", [((s >> 1) << 4) | ((s & 1) << 5) for s in FORWARD + (0, 1, 3, 2) + (0, 3)])
    regs = port.regs
    ha = pa.handler
    hb = pb.handler if pb.handler is not None else ha
    n = len(seq)
    micropython.heap_lock()
    try:
        for hint in (0, 1, -1, 0):
            dec.hint = hint
            for i in range(4000):
                regs[0] = seq[i % n]
                ha(pa)
                hb(pb)
    finally:
        micropython.heap_unlock()
    return dec


for mode in (X4, X2, X1):
    d = exercise(mode)
print("handler_alloc: ok, no allocation in any mode")
