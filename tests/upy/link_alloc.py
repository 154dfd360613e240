# Run under the MicroPython unix port: the slave's 50 Hz link path runs with the heap locked: parsing SET_SPEED and
# HEARTBEAT frames, decoding their fields, packing a TELEMETRY frame and sending it (Encoder.send: framed in its
# buffer and written with the stream's write(buf, n), no view made) (integers only here: floats are boxed on the
# unix port, not on the ESP8266).
import struct

import micropython

from common import frame
from common import messages as M

host = M.Encoder()
stream = bytearray()
for k in range(20):
    stream += bytes(host.encode(M.SET_SPEED, (2000 + k, -2000 - k, 300)))
    stream += bytes(host.encode(M.HEARTBEAT, (k, 1, 0, 0)))
stream += b"\x00\x01\x02\x03garbage\x00"  # and a rejected frame
n = len(stream)
seen = [0, 0]


def sink(msg_id, seq, flags, body, size):
    if msg_id == M.SET_SPEED:
        seen[0] += M.i16(body, 4) - M.i16(body, 6) + M.u16(body, 8)
    seen[1] += 1


class Uart:
    """The board's UART as the node writes to it: write(buf, n), the first n bytes of buf (kept here)."""

    def __init__(self):
        self.wire = bytearray(frame.MAX_WIRE)
        self.n = 0

    def write(self, data, n):
        wire = self.wire
        for i in range(n):
            wire[i] = data[i]
        self.n = n
        return n


p = frame.Parser(sink, M.SCHEMAS, M.SIZES)
slave = M.Encoder()
uart = Uart()
fmt = M.FORMATS[M.TELEMETRY]
whole = False  # (every global exists before the lock: a new one could grow the module's dict)
micropython.heap_lock()
try:
    p.feed(stream, n)  # as the node feeds its receive buffer
    struct.pack_into(fmt, slave.payload, 0, 123456, 2000, -2000, 1995, -2003, 98765, -98765, 900, -900, 1, 0)
    whole = slave.send(uart, M.TELEMETRY, None, 0)
finally:
    micropython.heap_unlock()
assert seen[1] == 40, seen
assert p.rejected() == 1
wire = uart.wire
assert whole and uart.n == M.SIZES[M.TELEMETRY] + 9 and wire[0] == 0 and wire[uart.n - 1] == 0
print("link_alloc: ok, parse and frame without allocating")
