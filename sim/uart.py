# A simulated UART line: bytes at baud-rate timing (10 bits a byte), a bounded receive buffer that overruns, and
# seeded fault injection (drops, bit flips, garbage bursts, duplicated bytes and writes, delays, disconnects, and
# the boot garbage every ESP8266 reset sends). SimUart is the board-side end, with machine.UART's calls.
import random
from collections import deque

# What a reset puts on the line: the ROM's 74880-baud log as a 115200-baud receiver sees it (line noise), then the
# MicroPython banner at 115200.
BOOT_NOISE_LEN = 120
BANNER = b"\r\nMicroPython v1.28.0 on 2026-04-06; ESP module with ESP8266\r\nType \"help()\" for more information.\r\n>>> "

NO_FAULTS = {
    "drop": 0.0,  # per byte
    "flip": 0.0,  # per byte: one random bit inverted
    "dup_byte": 0.0,  # per byte: delivered twice
    "dup_write": 0.0,  # per write (a whole frame, as the firmware writes them): sent twice
    "garbage": 0.0,  # per write: a burst of 1..garbage_max random bytes before it
    "garbage_max": 16,
    "delay": 0.0,  # per write: held back by up to delay_max_us (order kept)
    "delay_max_us": 20000.0,
}


class UartLine:
    """One direction of a serial link. send() at time t; bytes arrive one by one after their 10-bit time."""

    def __init__(self, baud=115200, rxbuf=256, faults=None, seed=0, fifo=0):
        self.byte_us = 10 * 1e6 / baud
        self.fifo = fifo  # RX FIFO threshold in bytes (the ESP8266 port: 16); 0: every byte at once
        self._fifo = []
        self._fifo_last = 0.0
        self._tout_us = 2 * self.byte_us  # UART_RX_TOUT_THRHD: 2 byte times of idle line
        self.rxbuf = rxbuf
        self.faults = dict(NO_FAULTS)
        if faults:
            for k in faults:
                if k not in NO_FAULTS:
                    raise ValueError("unknown UART fault " + k)
                self.faults[k] = faults[k]
        self.rng = random.Random(seed)
        self._wire = deque()  # (arrival_us, byte) in order
        self._rx = bytearray()  # received, not yet read (bounded by rxbuf)
        self._free_us = 0.0  # when the transmitter is idle again
        self.connected = True
        self.sent = 0
        self.delivered = 0
        self.overruns = 0
        self.corrupted_writes = 0  # writes touched by a byte fault

    def send(self, data, t_us):
        if not self.connected:
            return
        f = self.faults
        rng = self.rng
        data = bytes(data)
        self.sent += len(data)
        chunks = [data]
        if f["dup_write"] and rng.random() < f["dup_write"]:
            chunks.append(data)
        if f["garbage"] and rng.random() < f["garbage"]:
            chunks.insert(0, bytes(rng.randrange(256) for _ in range(rng.randint(1, int(f["garbage_max"])))))
        start = max(t_us, self._free_us)
        if f["delay"] and rng.random() < f["delay"]:
            start += rng.random() * f["delay_max_us"]
        t = start
        touched = False
        for chunk in chunks:
            for b in chunk:
                if f["drop"] and rng.random() < f["drop"]:
                    touched = True
                    continue
                if f["flip"] and rng.random() < f["flip"]:
                    b ^= 1 << rng.randrange(8)
                    touched = True
                t += self.byte_us
                self._wire.append((t, b))
                if f["dup_byte"] and rng.random() < f["dup_byte"]:
                    t += self.byte_us
                    self._wire.append((t, b))
                    touched = True
        if touched:
            self.corrupted_writes += 1
        self._free_us = t

    def inject(self, data, t_us):
        """Bytes on the line from outside the protocol (boot garbage, a noisy connector), without faults."""
        t = max(t_us, self._free_us)
        for b in data:
            t += self.byte_us
            self._wire.append((t, b))
        self._free_us = t

    def boot_garbage(self, t_us):
        self.inject(bytes(self.rng.randrange(256) for _ in range(BOOT_NOISE_LEN)) + BANNER, t_us)

    def disconnect(self):
        self.connected = False
        self._wire.clear()
        self._fifo.clear()

    def reconnect(self):
        self.connected = True

    def deliver(self, t_us):
        """Move every byte that has arrived by t_us into the receive buffer; a full buffer loses bytes (overrun).
        With an RX FIFO (`fifo`, the board's end), bytes reach the buffer in bursts, as the ESP8266's RX interrupt
        moves them: when the FIFO holds `fifo` bytes, or once the line has been idle for 2 byte times."""
        wire = self._wire
        fifo = self._fifo
        if not fifo and (not wire or wire[0][0] > t_us):
            return  # nothing has arrived since the last call
        while wire and wire[0][0] <= t_us:
            a, b = wire.popleft()
            if not self.connected:
                continue
            if not self.fifo:
                self._push(b)
                continue
            if fifo and a - self._fifo_last > self._tout_us:  # the line went idle: the last burst moved then
                self._flush()
            fifo.append(b)
            self._fifo_last = a
            if len(fifo) >= self.fifo:
                self._flush()
        if fifo and t_us - self._fifo_last >= self._tout_us:
            self._flush()

    def _push(self, b):
        if len(self._rx) >= self.rxbuf:
            self.overruns += 1
            return
        self._rx.append(b)
        self.delivered += 1

    def _flush(self):
        for b in self._fifo:
            self._push(b)
        self._fifo.clear()

    def take(self, n):
        out = bytes(self._rx[:n])
        self._rx = self._rx[n:]
        return out

    def waiting(self):
        return len(self._rx)

    def next_arrival(self):
        """When the next byte can be read: now if one is waiting, else its arrival time (inf: none on the way)."""
        if self._rx:
            return 0.0
        if self._fifo:  # in the FIFO: moved when it fills or the line goes idle (never later than this)
            return self._fifo_last + self._tout_us
        return self._wire[0][0] if self._wire else float("inf")


class SimUart:
    """The board's end of a link: reads from `rx`, writes to `tx`, on the simulator's clock, with machine.UART's
    calls as the ESP8266 port has them (UART(0, 115200, rxbuf=256, timeout=0)): readinto returns None at once when
    nothing is waiting, else reads on while the next byte comes within timeout_char (1 ms at 115200: the port's
    minimum) until nbytes. That wait holds the main loop; `wait_us` says how long, for the CPU model. Counters
    (`reads`, `bytes_in`, `writes`) tell the simulator what the firmware did in a pass."""

    TIMEOUT_CHAR_US = 1000.0  # 13000 // 115200 + 1 ms (ports/esp8266/machine_uart.c)

    def __init__(self, clock, rx, tx):
        self.clock = clock
        self.rx = rx
        self.tx = tx
        self.reads = 0
        self.bytes_in = 0
        self.writes = []  # message ids of the frames written (wire byte 3: COBS code, ver_flags, then msg_id)
        self.wait_us = 0.0

    def any(self):
        self.rx.deliver(self.clock.now_us)
        return 1 if self.rx.waiting() else 0  # the ESP8266 port answers 0 or 1

    def readinto(self, buf, nbytes=None):
        self.reads += 1
        now = self.clock.now_us
        line = self.rx
        line.deliver(now)
        if nbytes == 1 and line._rx:  # the firmware's byte-at-a-time read of a waiting byte: no wait, no scan
            buf[0] = line._rx.pop(0)
            self.bytes_in += 1
            return 1
        want = len(buf) if nbytes is None else min(nbytes, len(buf))
        if want <= 0 or not line.waiting():
            return None
        n = 0
        t = now
        while n < want:
            if not line.waiting():
                nxt = line.next_arrival()
                if nxt > t + self.TIMEOUT_CHAR_US:  # the gap that ends the read
                    self.wait_us += t + self.TIMEOUT_CHAR_US - now
                    break
                t = max(t, nxt)
                line.deliver(t)
                continue
            k = min(want - n, line.waiting())
            buf[n:n + k] = line.take(k)
            n += k
        else:
            self.wait_us += t - now
        self.bytes_in += n
        return n

    def read(self, n=-1):
        self.rx.deliver(self.clock.now_us)
        k = self.rx.waiting() if n < 0 else min(n, self.rx.waiting())
        return self.rx.take(k) if k else None

    def write(self, data, n=None):
        """The board's UART.write(buf[, max_len])."""
        if n is not None:
            data = bytes(memoryview(data)[:n])
        if len(data) > 3:
            self.writes.append(data[3])
        self.tx.send(data, self.clock.now_us)
        return len(data)

    @property
    def overruns(self):
        return self.rx.overruns
