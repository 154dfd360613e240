# Stand-in for the ESP8266 port's `machine` under the MicroPython unix port: Pin, PWM, UART, mem32 and freq with the
# port's arguments, limits and errors (MicroPython v1.28 ports/esp8266: machine_pin.c, machine_pwm.c, esppwm.c,
# machine_uart.c, uart.c, modmachine.c), on the simulated board of world.py. No `overruns` on UART: the port has none.
import world


class _Irq:
    def __init__(self, n):
        self._n = n

    def trigger(self, new=None):
        if new is not None:
            world.gpio.triggers[self._n] = new
        return world.gpio.triggers[self._n]


_PINS = (0, 1, 2, 3, 4, 5, 9, 10, 12, 13, 14, 15, 16)  # pyb_pin_obj: GPIO 6, 7, 8 and 11 have no Pin
_PWM_PINS = (0, 2, 4, 5, 12, 13, 14, 15)  # esppwm.c pin_num


def _pin_id(pin):
    if isinstance(pin, Pin):
        return pin.id
    if isinstance(pin, int) and pin in _PINS:
        return pin
    raise ValueError("invalid pin")


class Pin:
    IN = 0
    OUT = 1
    OPEN_DRAIN = 2
    PULL_UP = 1
    IRQ_RISING = 1
    IRQ_FALLING = 2

    def __init__(self, id, mode=-1, pull=None, *, value=None):
        self.id = _pin_id(id)
        if mode == -1:
            return
        if self.id == 16:
            if pull is not None:
                raise ValueError("Pin(16) doesn't support pull")
            if value is not None:
                world.gpio.gpio16 = 1 if value else 0
            return
        g = world.gpio
        bit = 1 << self.id
        if value is not None:
            g.latch = (g.latch | bit) if value else (g.latch & ~bit)
        g.outputs = (g.outputs | bit) if mode != Pin.IN else (g.outputs & ~bit)
        g.pwm_pins &= ~bit  # a pin set up again is a plain GPIO until a PWM takes it (pin_func_select)
        g.pwm_high &= ~bit

    def value(self, v=None):
        g = world.gpio
        if self.id == 16:
            if v is None:
                world.log.append("Pin(16).value() -> %d" % g.gpio16)
                return g.gpio16
            return None
        bit = 1 << self.id
        if v is None:
            return 1 if g.levels() & bit else 0
        g.latch = (g.latch | bit) if v else (g.latch & ~bit)
        return None

    def irq(self, handler=None, trigger=3, hard=False):
        if self.id >= 16:
            raise OSError("pin does not have IRQ capabilities")
        if hard:
            raise ValueError("hard IRQ not supported")
        g = world.gpio
        g.handlers[self.id] = handler
        g.pins[self.id] = self if handler is not None else None
        g.triggers[self.id] = trigger if handler is not None else 0
        g.status &= ~(1 << self.id)
        return _Irq(self.id)


class PWM:
    """Software PWM: one frequency for every channel, clamped to 1..1000 Hz (500 Hz when the first channel starts),
    duty 0..1023 (esppwm.c takes the duty as an int16, then clamps)."""

    _freq = 500

    def __init__(self, pin, freq=-1, duty=-1, duty_u16=-1, duty_ns=-1):
        n = _pin_id(pin)
        if n not in _PWM_PINS:
            raise ValueError("PWM not supported on pin %d" % n)
        self.pin = n
        g = world.gpio
        g.pwm_pins |= 1 << n
        self._duty = 0
        if freq != -1:
            PWM._freq = _clamp_freq(freq)
        if duty != -1:
            self._set(duty)
        if duty_u16 != -1:
            self._set(duty_u16 * 1000 // 65535)  # the constructor's duty_u16 maps to 0..1000 (machine_pwm.c)
        world.log.append("PWM(%d, freq=%d, duty=%d)" % (n, PWM._freq, self._duty))

    def _set(self, d):
        d = ((d + 32768) & 0xFFFF) - 32768  # int16_t
        d = 0 if d < 1 else (1023 if d >= 1023 else d)
        self._duty = d
        g = world.gpio
        bit = 1 << self.pin
        g.pwm_high = (g.pwm_high | bit) if d else (g.pwm_high & ~bit)

    def freq(self, f=None):
        if f is None:
            return PWM._freq
        if world.faults:
            world.fault("PWM.freq")
        PWM._freq = _clamp_freq(f)
        world.log.append("PWM.freq(%d)" % PWM._freq)
        return None

    def duty(self, d=None):
        if d is None:
            return self._duty
        self._set(d)
        return None

    def duty_u16(self, d=None):
        if d is None:
            return self._duty * 65535 // 1024
        self._set(d * 1024 // 65535)
        return None

    def deinit(self):
        self._set(0)


def _clamp_freq(f):
    f &= 0xFFFF  # uint16
    return 1 if f < 1 else (1000 if f > 1000 else f)


class UART:
    """UART0 reads and writes the simulated line; UART1 is TX-only (its writes are dropped)."""

    def __init__(self, id, baudrate=0, bits=0, parity=None, stop=0, *, tx=None, rx=None, rxbuf=0, timeout=0,
                 timeout_char=0):
        if id != 0 and id != 1:
            raise ValueError("UART(%d) does not exist" % id)
        if (tx is None) != (rx is None) or (tx is not None and (_pin_id(tx), _pin_id(rx)) not in ((1, 3), (15, 13))):
            raise ValueError("invalid tx/rx")
        self.id = id
        self.baudrate = baudrate if baudrate > 0 else 115200
        if self.baudrate != world.BAUD:
            raise ValueError("the fake line runs at 115200 only")
        self.timeout = timeout
        self.timeout_char = max(timeout_char, 13000 // self.baudrate + 1)  # machine_uart.c's minimum: 1 ms here
        world.log.append("UART(%d, %d, rxbuf=%d, timeout=%d, timeout_char=%d)"
                         % (id, self.baudrate, rxbuf, timeout, self.timeout_char))
        if id == 0:
            line = world.line
            line.timeout_us = timeout * 1000
            line.timeout_char_us = self.timeout_char * 1000
            if rxbuf > 0:
                line.set_rxbuf(rxbuf)

    def readinto(self, buf, nbytes=-1):
        if self.id == 1:
            raise OSError("UART(1) can't read")
        n = len(buf) if nbytes < 0 or nbytes > len(buf) else nbytes
        if world.faults:
            world.fault("UART.readinto")
        return world.line.readinto(buf, n)

    def read(self, nbytes=-1):
        buf = bytearray(nbytes if nbytes >= 0 else 256)
        n = self.readinto(buf)
        return None if n is None else bytes(buf[:n])

    def write(self, data, n=-1):  # (the port's stream write: write(buf) or write(buf, max_len))
        if self.id == 1:
            return len(data) if n < 0 else n
        return world.line.write(data, n)

    def any(self):
        return 0 if self.id == 1 else world.line.any()

    def deinit(self):
        pass


class _Mem32:
    """machine.mem32, for the one register the firmware reads: GPIO_IN (0x60000318) returns the strap bits 16..18
    and the level of every pad 0..15, outputs included, so a reader must mask the bits it wants."""

    def __getitem__(self, addr):
        if addr != world.GPIO_IN:
            raise ValueError("the fake mem32 has only GPIO_IN (0x60000318)")
        return world.STRAP | world.gpio.levels()

    def __setitem__(self, addr, value):
        raise ValueError("the fake mem32 is read-only")


mem32 = _Mem32()


def freq(hz=None):
    if hz is None:
        return world.cpu_hz
    if hz // 1000000 != 80 and hz // 1000000 != 160:
        raise ValueError("frequency can only be either 80Mhz or 160MHz")
    world.cpu_hz = (hz // 1000000) * 1000000
    world.log.append("freq(%d)" % world.cpu_hz)
    return None
