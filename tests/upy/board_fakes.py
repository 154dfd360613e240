# The smallest stand-ins for machine's Pin, PWM and the clock, so that the heap check counts the firmware, not the
# simulator (on the board these are built into the firmware image and cost no heap).
from array import array

MASK = (1 << 30) - 1  # (folded when compiled: a small int at run time)
_HALF = 1 << 29


class Clock:
    """time's ticks: values in [0, 2**30), as the board's. No intermediate leaves the small-int range of a 31-bit
    build (-2**30 .. 2**30 - 1): on one configured like the ESP8266 (docs/memory.md) the stand-in would otherwise
    make a big int on every call past the wrap, heap the board's C ticks never take."""

    def __init__(self, start):
        self.now_us = 0
        self._offset = start

    def ticks_us(self):
        return self.ticks_add(self._offset, self.now_us)

    def ticks_ms(self):
        off = self._offset
        return self.ticks_add(off // 1000, (self.now_us + off % 1000) // 1000)  # (the same as (us + off) // 1000)

    def ticks_diff(self, new, old):
        d = new - old
        if d >= _HALF:
            return d - _HALF - _HALF
        if d < -_HALF:
            return d + _HALF + _HALF
        return d

    def ticks_add(self, t, d):
        if d >= 0:
            w = t - (MASK - d) - 1  # t + d - 2**30
            return w if w >= 0 else t + d
        s = t + d
        return s if s >= 0 else s + MASK + 1

    def advance_to(self, t_us):
        assert 0 <= t_us <= MASK  # (ticks_add's arithmetic holds for offsets within one period: 17.9 min of runs)
        self.now_us = t_us


class Pin:
    IN = 0
    OUT = 1
    IRQ_RISING = 1
    IRQ_FALLING = 2

    def __init__(self, regs, bit):
        self.regs = regs
        self.bit = bit
        self.handler = None

    def value(self, v=None):
        if v is None:
            return (self.regs[0] >> self.bit) & 1
        if v:
            self.regs[0] |= 1 << self.bit
        else:
            self.regs[0] &= ~(1 << self.bit)

    def irq(self, handler=None, trigger=3, hard=False):
        self.handler = handler


class PWM:
    def __init__(self):
        self.d = 0

    def duty(self, d=None):
        if d is None:
            return self.d
        self.d = d


def port():
    return array("i", [0])


class Socket:
    """A client's connection as lwIP hands it to the board, non-blocking: readinto() gives what feed() queued (None
    when nothing), write() takes everything and keeps a count. On the board the socket object is the firmware's
    (counted); its buffers are the SDK's (not the GC heap)."""

    def __init__(self):
        self.inbox = None
        self.written = 0

    def setblocking(self, flag):
        pass

    def feed(self, data):
        self.inbox = data

    def readinto(self, buf):
        d = self.inbox
        if d is None:
            return None
        self.inbox = None
        for i in range(len(d)):
            buf[i] = d[i]
        return len(d)

    def write(self, data, n=-1):  # (lwIP's stream write: write(buf[, max_len]))
        if n < 0:
            n = len(data)
        self.written += n
        return n

    def close(self):
        pass


class Listener:
    """A listening socket with `conns` waiting to be accepted (accept() raises OSError, EAGAIN, when none)."""

    def __init__(self, conns):
        self.waiting = list(conns)

    def ready(self):
        return len(self.waiting) > 0

    def accept(self):
        if not self.waiting:
            raise OSError(11)
        return self.waiting.pop(), None
