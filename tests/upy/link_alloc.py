# Run under the MicroPython unix port: the slave's 50 Hz link path runs with the heap locked: parsing SET_SPEED and
# HEARTBEAT frames, decoding their fields, packing and framing a TELEMETRY frame (integers only here: floats are
# boxed on the unix port, not on the ESP8266).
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


p = frame.Parser(sink, M.SCHEMAS, M.SIZES)
slave = M.Encoder()
fmt = M.FORMATS[M.TELEMETRY]
slave.finish(M.TELEMETRY)  # the first frame of a type makes its view, once
micropython.heap_lock()
try:
    p.feed(stream, n)  # as the node feeds its receive buffer
    struct.pack_into(fmt, slave.payload, 0, 123456, 2000, -2000, 1995, -2003, 98765, -98765, 900, -900, 1, 0)
    wire = slave.finish(M.TELEMETRY)
finally:
    micropython.heap_unlock()
assert seen[1] == 40, seen
assert p.rejected() == 1
assert wire[0] == 0 and wire[len(wire) - 1] == 0
print("link_alloc: ok, parse and frame without allocating")
