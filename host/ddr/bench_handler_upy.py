# Runs under the MicroPython unix port (ddr bench): cost of each encoder handler against an empty method call.
# Prints one line per mode and path: "<mode> <path> <handler_ns> <empty_ns> <ratio>", the loop's own cost taken
# out; each figure is the best of interleaved repetitions, so a busy machine inflates neither side alone.
import time

from sim.hal import GpioPort, SimPin
from slave.quadrature import X1, X2, X4, QuadratureDecoder

N = 100000
A, B = 1 << 4, 1 << 5
# what each mode's handler reads when turning forward: x4 every state, x2 at A's edges, x1 at A's rising edge
FORWARD = {X4: [A, A | B, B, 0], X2: [A, B, A, B], X1: [A, A, A, A]}
REPEAT = 15


class Empty:
    def handler(self, pin):
        pass


def loop_only(h, regs, seq, pin):
    t0 = time.ticks_us()
    for i in range(N):
        regs[0] = seq[i & 3]
    return time.ticks_diff(time.ticks_us(), t0)


def timed(h, regs, seq, pin):
    t0 = time.ticks_us()
    for i in range(N):
        regs[0] = seq[i & 3]
        h(pin)
    return time.ticks_diff(time.ticks_us(), t0)


def decoders():
    """Every decode mode and handler path: (mode, path, port, pin A, decoder), the decoder's handler on pin A.
    Shared with bench_cpu_upy.py, which times the same handlers through the scheduler."""
    for mode in (X4, X2, X1):
        for path, hint in (("channels", 0), ("hinted", 1)):
            port = GpioPort()
            pa = SimPin(port, 4)
            pb = SimPin(port, 5)
            dec = QuadratureDecoder(pa, pb, port.regs, 0, 4, 5, mode, False)
            dec.hint = hint
            yield mode, path, port, pa, dec


def main():
    empty = Empty().handler
    for mode, path, port, pa, _ in decoders():
        seq = FORWARD[mode]
        best = [1 << 30, 1 << 30, 1 << 30]
        for _ in range(REPEAT):
            for k, (f, h) in enumerate(((loop_only, empty), (timed, pa.handler), (timed, empty))):
                t = f(h, port.regs, seq, pa)
                if t < best[k]:
                    best[k] = t
        handler = (best[1] - best[0]) * 1000.0 / N
        call = (best[2] - best[0]) * 1000.0 / N
        print("%d %s %.1f %.1f %.3f" % (mode, path, handler, call, handler / call))


if __name__ == "__main__":
    main()
