# Runs under the MicroPython unix port (ddr bench): encode plus decode of one TELEMETRY frame, microseconds.
import time

from common import frame
from common import messages as M

N = 5000
VALUES = (123456, 4500, -4500, 4490, -4512, 123456, -98765, 900, -901, 1, 0)


def main():
    e = M.Encoder()
    seen = [0]

    def sink(msg_id, seq, flags, body, n):
        seen[0] += 1
        M.unpack(msg_id, body)

    p = frame.Parser(sink, M.SCHEMAS, M.SIZES)
    wire = bytearray(frame.MAX_WIRE)  # what a UART readinto() would have filled
    best = 1 << 30
    for _ in range(5):
        t0 = time.ticks_us()
        for _ in range(N):
            out = e.encode(M.TELEMETRY, VALUES)
            n = len(out)
            wire[:n] = out
            p.feed(wire, n)
        best = min(best, time.ticks_diff(time.ticks_us(), t0))
    assert seen[0] == 5 * N
    print("%.2f" % (best / N))


main()
