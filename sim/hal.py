# Simulated board hardware handed to the firmware: clock, GPIO port and pins, PWM. Runs under CPython and MicroPython.
#
# The fakes behave like the ESP8266 port where the firmware could tell the difference: ticks wrap at 2**30,
# Pin.irq(hard=True) raises ValueError, PWM has one frequency for all channels (clamped to 1..1000 Hz) and duty 0..1023.
from array import array

TICKS_PERIOD = 1 << 30
_TICKS_MASK = TICKS_PERIOD - 1
_TICKS_HALF = TICKS_PERIOD >> 1


class SimClock:
    """Virtual microsecond clock. `now_us` is the simulator's unbounded time; ticks_* are what the board sees."""

    def __init__(self, start_ticks_us=0):
        self.now_us = 0
        self._offset = start_ticks_us  # start near the wrap to prove the firmware never subtracts ticks

    def ticks_us(self):
        return (self.now_us + self._offset) & _TICKS_MASK

    def ticks_ms(self):
        return ((self.now_us + self._offset) // 1000) & _TICKS_MASK

    def ticks_diff(self, new, old):
        return ((new - old + _TICKS_HALF) & _TICKS_MASK) - _TICKS_HALF

    def ticks_add(self, ticks, delta):
        return (ticks + delta) & _TICKS_MASK

    def to_sim_us(self, ticks):
        """Simulator time of a ticks value that lies within half a period of now."""
        return self.now_us + self.ticks_diff(ticks, self.ticks_us())

    def advance_to(self, t_us):
        if t_us < self.now_us:
            raise ValueError("the simulated clock cannot go backwards")
        self.now_us = t_us


class GpioPort:
    """The GPIO input register: bit n is the level of GPIO n. `regs[0]` is what the firmware reads."""

    def __init__(self):
        self.regs = array("i", [0])

    def level(self, bit):
        return (self.regs[0] >> bit) & 1

    def set_level(self, bit, value):
        if value:
            self.regs[0] |= 1 << bit
        else:
            self.regs[0] &= ~(1 << bit)


class SimPin:
    IN = 0
    OUT = 1
    PULL_UP = 1
    IRQ_RISING = 1
    IRQ_FALLING = 2

    def __init__(self, port, bit, mode=IN, value=None):
        self.port = port
        self.bit = bit
        self.mode = mode
        self.handler = None
        self.trigger = 0
        if value is not None:
            port.set_level(bit, value)

    def value(self, v=None):
        if v is None:
            return self.port.level(self.bit)
        self.port.set_level(self.bit, v)
        return None

    def irq(self, handler=None, trigger=3, hard=False):
        if hard:
            raise ValueError("hard IRQ not supported")
        if self.bit == 16:
            raise ValueError("pin does not have IRQ capabilities")
        self.handler = handler
        self.trigger = trigger if handler is not None else 0
        return self


class PwmBank:
    """The ESP8266's software PWM: one frequency shared by every channel."""

    def __init__(self, freq=1000):
        self.freq = freq

    def set_freq(self, freq):
        self.freq = 1 if freq < 1 else (1000 if freq > 1000 else freq)


class SimPWM:
    def __init__(self, bank, pin, freq=None, duty=0):
        if pin.bit == 16:
            raise ValueError("PWM not supported on pin 16")
        self.bank = bank
        self.pin = pin
        self._duty = 0
        if freq is not None:
            bank.set_freq(freq)
        self.duty(duty)

    def freq(self, f=None):
        if f is None:
            return self.bank.freq
        self.bank.set_freq(f)
        return None

    def duty(self, d=None):
        if d is None:
            return self._duty
        self._duty = 0 if d < 0 else (1023 if d > 1023 else int(d))
        return None


class HBridge:
    """One L298N channel: EN from a PWM, IN1 from a pin (IN2 = NOT IN1). signed_duty() is what the motor sees."""

    def __init__(self, pwm, in1):
        self.pwm = pwm
        self.in1 = in1

    def signed_duty(self):
        d = self.pwm.duty()
        return d if self.in1.value() else -d


class IdealEncoderDriver:
    """Drives one encoder's two pins through channel states (A<<1 | B) with zero-latency interrupts: each change sets
    the levels, then calls the handler registered on the pin that changed if its trigger matches the edge. The
    firmware tests use it for exact edge sequences; the simulator's IRQ model is the realistic counterpart."""

    def __init__(self, port, pin_a, pin_b, state=0):
        self.port = port
        self.pins = (pin_a, pin_b)
        self.state = state
        self._write(state)

    def _write(self, s):
        self.pins[0].value((s >> 1) & 1)
        self.pins[1].value(s & 1)

    def goto(self, s):
        """Move to state s; both channels may change (an impossible transition), A's edge is served first."""
        old = self.state
        self._write(s)
        self.state = s
        for ch in (0, 1):
            shift = 1 - ch
            was = (old >> shift) & 1
            now = (s >> shift) & 1
            if was == now:
                continue
            pin = self.pins[ch]
            edge = pin.IRQ_RISING if now else pin.IRQ_FALLING
            if pin.handler is not None and pin.trigger & edge:
                pin.handler(pin)

    def steps(self, n):
        """n quarter-cycles forward (n > 0) or backward (n < 0)."""
        order = (0, 2, 3, 1)
        i = order.index(self.state)
        d = 1 if n > 0 else -1
        for _ in range(n if n > 0 else -n):
            i = (i + d) % 4
            self.goto(order[i])
