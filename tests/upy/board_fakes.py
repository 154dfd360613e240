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
