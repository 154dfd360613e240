# Quadrature decoding of one wheel encoder from scheduled pin interrupts: x4, x2 and x1 modes.
#
# The handlers are integer-only and allocation-free: they read both channels in one access to the GPIO input
# register (`port[addr]`, machine.mem32 at GPIO_IN on the board, an array in the simulator), look the step up and
# add it. On the ESP8266 a handler runs ~0.1 ms after its edge (scheduled, not hard), so at speed the other channel
# may already have moved when it is read; above a few rad/s the control tick therefore sets `hint` to the
# direction of travel and every callback counts one step that way (docs/encoders.md has the numbers).
try:
    from micropython import const
except ImportError:  # CPython: const is the identity
    def const(x):  # type: ignore[misc]
        return x

X4 = const(4)  # both edges of A and B: 1560 counts/rev on the 390-line encoder
X2 = const(2)  # both edges of A: 780 counts/rev
X1 = const(1)  # rising edge of A: 390 counts/rev

# Channel state s = A<<1 | B; forward (A leads B) runs 0 -> 2 -> 3 -> 1 -> 0.
# _STEP[prev<<2 | new] is the step plus one: 0 = -1, 1 = none, 2 = +1, 3 = impossible (a state was skipped).
_STEP = b"\x01\x00\x02\x03\x02\x01\x03\x00\x00\x03\x01\x02\x03\x02\x00\x01"
_IMPOSSIBLE = const(3)


class QuadratureDecoder:
    """Counts one encoder. `count` (signed, in counts of this mode) and `missed` only ever grow from the handlers."""

    def __init__(self, pin_a, pin_b, port, addr, bit_a, bit_b, mode, hard):
        if mode != X4 and mode != X2 and mode != X1:  # (no tuple to test against: it would sit in RAM)
            raise ValueError("decode mode must be 4, 2 or 1")
        self.mode = mode
        self.counts_per_rev = 390 * mode
        self.count = 0
        self.missed = 0  # impossible transitions: an edge was lost or read too late
        self.hint = 0  # +1/-1: direction of travel, set by the control tick when fast; 0: decide from the channels
        self._port = port
        self._addr = addr
        self._mask_a = 1 << bit_a
        self._mask_b = 1 << bit_b
        self._mask_ab = self._mask_a | self._mask_b
        v = port[addr]  # the channel state from the pins
        self._a = 1 if v & self._mask_a else 0
        self._state = (self._a << 1) | (1 if v & self._mask_b else 0)
        both = pin_a.IRQ_RISING | pin_a.IRQ_FALLING
        if mode == X4:
            handler = self._edge_x4
            pin_b.irq(handler=handler, trigger=both, hard=hard)
        else:
            handler = self._edge_x2 if mode == X2 else self._edge_x1
            pin_b.irq(handler=None)  # a decoder built before, in x4, may have left one there
        pin_a.irq(handler=handler, trigger=pin_a.IRQ_RISING if mode == X1 else both, hard=hard)

    # The handlers: with a hint, one step in its direction; without, the step from both channels in one read.
    # x4 and x2 keep their channel state current under the hint too, so that callbacks still queued when it is
    # released compare against the state their predecessors saw (x1 keeps no state).

    def _edge_x4(self, pin):
        v = self._port[self._addr]
        s = (2 if v & self._mask_a else 0) | (1 if v & self._mask_b else 0)
        d = self.hint
        if d:
            self.count += d
            self._state = s
            return
        d = _STEP[(self._state << 2) | s]
        self._state = s
        if d == _IMPOSSIBLE:
            self.missed += 1
        else:
            self.count += d - 1

    def _edge_x2(self, pin):
        v = self._port[self._addr]
        a = 1 if v & self._mask_a else 0
        d = self.hint
        if d:
            self.count += d
            self._a = a
            return
        if a == self._a:  # A did not change since the last callback: an edge was lost or read late
            self.missed += 1
            return
        self._a = a
        if a == (0 if v & self._mask_b else 1):
            self.count += 1
        else:
            self.count -= 1

    def _edge_x1(self, pin):
        d = self.hint
        if d:
            self.count += d
            return
        v = self._port[self._addr] & self._mask_ab
        if v == self._mask_a:  # A high, B low: A rose turning forward
            self.count += 1
        elif v == self._mask_ab:  # both high: A rose turning backward
            self.count -= 1
        else:  # A already low again: read too late to tell the direction
            self.missed += 1
