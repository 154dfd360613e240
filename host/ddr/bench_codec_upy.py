# Runs under the MicroPython unix port (ddr bench): the slave's cost per frame, microseconds: packing and framing
# one TELEMETRY frame the way the node does (struct.pack_into, Encoder.finish) plus parsing one received frame of the
# same size from a receive buffer and reading its fields (nothing allocates, so no GC time is measured).
import struct
import time

from common import frame
from common import messages as M

N = 5000
FMT = M.FORMATS[M.TELEMETRY]


def main():
    tx = M.Encoder()
    rx = bytearray(bytes(M.Encoder().encode(M.TELEMETRY, (123456, 4500, -4500, 4490, -4512, 123456, -98765, 900,
                                                         -901, 1, 0))))  # what readinto() would have filled
    n = len(rx)
    seen = [0]

    def sink(msg_id, seq, flags, body, size):
        seen[0] += M.i16(body, 8)

    p = frame.Parser(sink, M.SCHEMAS, M.SIZES)
    best = 1 << 30
    for _ in range(5):
        t0 = time.ticks_us()
        for k in range(N):
            struct.pack_into(FMT, tx.payload, 0, k, 4500, -4500, 4490, -4512, 123456, -98765, 900, -901, 1, 0)
            tx.finish(M.TELEMETRY)
            p.feed(rx, n)
        best = min(best, time.ticks_diff(time.ticks_us(), t0))
    assert p.frames == 5 * N
    print("%.2f" % (best / N))


main()
