# The smallest stand-ins for machine's Pin, PWM and the clock, so that the heap check counts the firmware, not the
# simulator (on the board these are built into the firmware image and cost no heap).
from array import array

MASK = (1 << 30) - 1


class Clock:
    def __init__(self, start):
        self.now_us = 0
        self._offset = start

    def ticks_us(self):
        return (self.now_us + self._offset) & MASK

    def ticks_ms(self):
        return ((self.now_us + self._offset) // 1000) & MASK

    def ticks_diff(self, new, old):
        return ((new - old + (1 << 29)) & MASK) - (1 << 29)

    def ticks_add(self, t, d):
        return (t + d) & MASK

    def advance_to(self, t_us):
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
