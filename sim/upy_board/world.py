# The simulated ESP8266 behind the fake `machine`, `os` and `time` of this directory (MicroPython unix port only):
# pad levels and pin interrupts, UART0's line with its RX FIFO and ring buffer, the REPL's hold on UART0, and a log
# of the board-only calls by which a test checks the boot order. A test drives it; the firmware never sees it.
#
# Put this directory first on MICROPYPATH: its machine.py, os.py and time.py then shadow the unix port's own.
# Everything the firmware reaches from its main loop (pad reads, interrupts, UART reads and writes, ticks) is
# allocation-free, so that micropython.heap_lock() around a main-loop pass measures the firmware alone.
from array import array

import micropython
import time  # the virtual clock beside this file

GPIO_IN = 0x60000318
# GPIO_IN bits 16 and up latch the boot strapping at reset, as the boot mode GPIO15 << 2 | GPIO0 << 1 | GPIO2
# (the Arduino core reads (GPI >> 16) & 0xf in cores/esp8266/Updater.cpp); 3 is a flash boot.
STRAP = 0b011 << 16
BAUD = 115200
_TENTHS_US = 10000000  # 10 bits a byte: n bytes take (n * _TENTHS_US) // BAUD us
_FIFO_FULL = 16  # uart.c: the RX interrupt moves the FIFO into the ring once it holds 16 bytes ...
_TOUT_BYTES = 2  # ... or once the line has been idle for 2 byte times (UART_RX_TOUT_THRHD)
_TX_FIFO_STOP = 126  # uart_tx_one_char busy-waits while the 128-byte TX FIFO holds this many
_UART_PADS = (1 << 1) | (1 << 3)  # GPIO1 (TX) and GPIO3 (RX) idle high


class Gpio:
    """GPIO0..15 levels as GPIO_IN reads them (outputs read their driven level, inputs what drives them), GPIO16,
    and the pin-interrupt path: an edge sets the pin's status bit (edges merge until served) and is scheduled with
    micropython.schedule the next time the firmware reads the clock or touches the UART (every pass starts with
    one or the other), so that the callback runs inside the pass, between its bytecodes, as the board's scheduled
    handlers do."""

    def __init__(self):
        self.ext = _UART_PADS | (1 << 0) | (1 << 2)  # what drives the inputs (the strap pins' pull-ups too)
        self.latch = 0  # output register
        self.outputs = 0  # pins configured as outputs
        self.pwm_pins = 0  # pins a PWM drives
        self.pwm_high = 0  # of which duty > 0: sampled high (a running PWM reads either level)
        self.gpio16 = 1  # the maintenance jumper's pull-up: 0 when the jumper is fitted
        self.handlers = [None] * 16
        self.pins = [None] * 16  # the Pin object each handler is called with
        self.triggers = bytearray(16)
        self.status = 0  # edges waiting to be scheduled
        self.served = 0  # handler calls
        self.irq_errors = 0  # exceptions out of a handler (the board would print them and go on)

    def levels(self):
        plain = ~self.pwm_pins
        return (self.latch & self.outputs & plain) | (self.ext & ~self.outputs & plain) | self.pwm_high

    def drive(self, n, level):
        """The outside world sets input pin n; an edge its trigger selects becomes pending."""
        if n == 16:
            self.gpio16 = 1 if level else 0
            return
        bit = 1 << n
        old = self.levels() & bit
        self.ext = (self.ext | bit) if level else (self.ext & ~bit)
        new = self.levels() & bit
        if old != new and self.handlers[n] is not None and self.triggers[n] & (1 if new else 2):  # RISING, FALLING
            self.status |= bit

    def deliver(self):
        """Queue the pending edges, lowest pin first, as the port's GPIO interrupt does (machine_pin.c)."""
        s = self.status
        if not s:
            return
        self.status = 0
        n = 0
        while s:
            if s & 1:
                micropython.schedule(_dispatch, n)
            s >>= 1
            n += 1


def _dispatch(n):
    h = gpio.handlers[n]
    if h is None:
        return
    gpio.served += 1
    try:
        h(gpio.pins[n])
    except Exception:  # the test sees it through irq_errors (a MemoryError here means the handler allocated)
        gpio.irq_errors += 1


class Uart0Line:
    """UART0 at 115200: the master's bytes on the wire, the RX FIFO moved into the ring buffer in bursts by the
    interrupt, the ring (rxbuf + 1 slots, rxbuf usable; a full ring drops new bytes silently, as ringbuf_put does),
    and what the firmware writes. While the REPL holds UART0 its bytes go to the REPL's stdin instead."""

    def __init__(self):
        self.wire_t = array("i")  # when each byte sent by the master has fully arrived (us; "q" reads allocate)
        self.wire_b = bytearray()
        self.wire_i = 0  # the next byte still in the FIFO
        self.wire_free = 0  # us: when the master's transmitter is idle
        self.burst = 0  # bytes the next RX interrupt moves (set by _next_arrival)
        self.ring = bytearray(17)  # UART0_STATIC_RXBUF_LEN: 16 slots, 15 usable
        self.head = 0
        self.tail = 0
        self.dropped = 0  # ring overruns (the board counts none: no API tells)
        self.repl_bytes = 0  # bytes the REPL swallowed
        self.repl_ctrl_c = 0  # of which 0x03: a KeyboardInterrupt, had the REPL's Ctrl-C been on
        self.repl_until = -1  # us: when the REPL let go of UART0; -1: it still holds it
        self.tx = bytearray(8192)  # take_tx() empties it (about 2 s of telemetry and heartbeats)
        self.tx_n = 0
        self.tx_free = 0  # us: when the transmitter has sent everything written
        self.timeout_us = 0
        self.timeout_char_us = 1000

    # the master's side

    def send(self, data, at_us=-1):
        """The master transmits `data` at at_us (default now), or once it has sent what it is still sending."""
        now = time.now_us() if at_us < 0 else at_us
        start = self.wire_free if self.wire_free > now else now
        for k in range(len(data)):
            self.wire_t.append(start + ((k + 1) * _TENTHS_US + BAUD - 1) // BAUD)
            self.wire_b.append(data[k])
        self.wire_free = start + (len(data) * _TENTHS_US + BAUD - 1) // BAUD

    def take_tx(self):
        """Everything the firmware wrote since the last call."""
        out = bytes(self.tx[:self.tx_n])
        self.tx_n = 0
        return out

    def waiting(self):
        return (self.tail - self.head) % len(self.ring)

    # the RX interrupt

    def _next_arrival(self):
        """us of the next RX interrupt, which moves `self.burst` bytes: when the FIFO reaches 16 bytes or the line
        has gone idle; -1 if nothing is on the way."""
        t = self.wire_t
        i = self.wire_i
        end = len(t)
        if i >= end:
            return -1
        gap = _TOUT_BYTES * _TENTHS_US // BAUD
        k = i
        while k + 1 < end and k + 1 - i < _FIFO_FULL and t[k + 1] - t[k] <= gap:
            k += 1
        self.burst = k + 1 - i
        return t[k] if self.burst == _FIFO_FULL else t[k] + gap

    def deliver(self):
        """Run the RX interrupts due by now. Allocation-free (the wire arrays grow only from the test)."""
        now = time.now_us()
        ring = self.ring
        size = len(ring)
        while True:
            t_isr = self._next_arrival()
            if t_isr < 0 or t_isr > now:
                return
            held = self.repl_until < 0 or t_isr < self.repl_until
            i = self.wire_i
            for k in range(i, i + self.burst):
                b = self.wire_b[k]
                if held:
                    self.repl_bytes += 1
                    if b == 3:
                        self.repl_ctrl_c += 1
                elif (self.tail + 1) % size == self.head:
                    self.dropped += 1
                else:
                    ring[self.tail] = b
                    self.tail = (self.tail + 1) % size
            self.wire_i = i + self.burst

    def set_rxbuf(self, n):
        """A new ring (what was in the old one is lost, as with uart0_set_rxbuf)."""
        self.deliver()
        self.ring = bytearray(n + 1)
        self.head = 0
        self.tail = 0

    # the firmware's side (machine.UART)

    def _wait(self, limit_us):
        """uart_rx_wait: busy-wait up to limit_us for a byte in the ring; True if one is there."""
        gpio.deliver()
        self.deliver()
        if self.head != self.tail:
            return True
        t = self._next_arrival()
        now = time.now_us()
        if t < 0 or t - now > limit_us:
            time.advance(limit_us)
            return False
        time.advance(t - now)
        self.deliver()
        return self.head != self.tail

    def readinto(self, buf, n):
        """machine_uart.c's read: wait `timeout` for a first byte (None if none came), then up to `timeout_char`
        for each next one, until n bytes."""
        if n == 0:
            return 0
        if not self._wait(self.timeout_us):
            return None
        ring = self.ring
        size = len(ring)
        k = 0
        while True:
            buf[k] = ring[self.head]
            self.head = (self.head + 1) % size
            k += 1
            if k == n or not self._wait(self.timeout_char_us):
                return k

    def write(self, data, n=-1):
        """uart_tx_one_char per byte: it waits while the TX FIFO holds 126 bytes, so a long write costs time. n: the
        stream's max_len (the first n bytes of data)."""
        gpio.deliver()
        now = time.now_us()
        n = len(data) if n < 0 or n > len(data) else n
        free = self.tx_free if self.tx_free > now else now
        queued = ((free - now) * BAUD) // _TENTHS_US
        over = queued + n - _TX_FIFO_STOP
        if over > 0:
            time.advance((over * _TENTHS_US) // BAUD)
        tx = self.tx
        i = self.tx_n
        for k in range(n):
            tx[i + k] = data[k]
        self.tx_n = i + n
        self.tx_free = free + (n * _TENTHS_US) // BAUD
        return n

    def any(self):
        gpio.deliver()
        self.deliver()
        return 1 if self.head != self.tail else 0  # uart_rx_any: 0 or 1, never a count


# The board: power_up() makes a fresh one ----------------------------------------------------------------------------

def _serve_irqs():
    gpio.deliver()
    while at and time.now_us() >= at[0][0]:
        at.pop(0)[1]()  # a scheduled event of the test (a host connecting, reading)


def _log_sleep(us):
    log.append("sleep %d ms, motors %s" % (us // 1000, "ON" if gpio.pwm_high else "off"))


gpio = Gpio()
line = Uart0Line()
log = []  # type: list[str]  # the board-only calls in order: "PWM(13, freq=1000, duty=0)", "dupterm(None, 1)", ...
cpu_hz = 80000000
dupterm_slots = [None, "REPL"]  # main.c puts UART0 on slot 1 at every reset
faults = {}  # type: dict[str, list]  # call name -> [us, exception]: that call raises once, at or after that time
at = []  # type: list  # [(us, function)] in time order: each runs once, at the first clock read at or after it


def fault(name):
    """Raise the exception armed for this call (machine.py's calls name themselves), once."""
    f = faults.get(name)
    if f is not None and time.now_us() >= f[0]:
        del faults[name]
        log.append("raise %s in %s" % (f[1].__name__, name))
        raise f[1]()


def power_up(jumper=False, cut_at_us=-1, read_cost_us=0):
    """A reset: fresh pads, line, log and clock. jumper: GPIO16 held to GND; cut_at_us: when the clock ends the run
    with SystemExit; read_cost_us: time each clock read lets pass, for runs the test does not step (time.py)."""
    global gpio, line, log, cpu_hz, dupterm_slots, faults, at
    gpio = Gpio()
    gpio.gpio16 = 0 if jumper else 1
    line = Uart0Line()
    log = []
    cpu_hz = 80000000
    dupterm_slots = [None, "REPL"]
    faults = {}
    at = []
    time.power_up(cut_at_us, read_cost_us)
    time.on_read = _serve_irqs
    time.on_sleep = _log_sleep


def dupterm(stream, index):
    log.append("dupterm(%s, %d)" % ("None" if stream is None else "stream", index))
    prev = dupterm_slots[index]
    dupterm_slots[index] = stream
    if index == 1 and line.repl_until < 0 and stream is None:
        line.deliver()  # what came in while the REPL held UART0 stays the REPL's
        line.repl_until = time.now_us()
    return prev
