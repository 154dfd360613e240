# Run under `micropython -X heapsize=N`: the whole slave (node, codec, velocity loop) loads, builds and runs control
# ticks with link traffic, and prints what it used (how the figures are read: docs/memory.md).
# Usage: heap_slave.py loop|node [IMAGE]
#   loop: the velocity loop alone, driven directly; node: the whole slave with its UART link.
#   IMAGE: a ROMFS image (`make romfs`): mounted at /rom through vfs.VfsRom and the only place firmware may come from;
#   without it the firmware comes from MICROPYPATH (.mpy or .py files).
# Output: "heap_slave MODE: ok; key=value ..." in bytes of the unix port's heap (gc.mem_free differences after
# gc.collect, from `free0`, the baseline just before the firmware loads). The script itself allocates nothing after
# the baseline but the objects the board would have in its heap too (PWM, the UART and its 256-byte buffer, the
# hardware dict); the pins, the registers and the clock are static C objects there: their stand-ins come before it.
# slave/board.py is imported (main.py does) but not run: it needs the board.
import gc
import micropython
import sys

# The stand-ins for machine are built into the board's firmware and cost no heap there: loaded before the baseline.
import board_fakes as F

SAMPLE_TICKS = 10  # a collected sample of the live heap every this many ticks
FIRMWARE = ("slave", "common")


class FakeUart:
    """A preallocated byte queue: what the script queues arrives on the next reads; what the node writes is counted
    and dropped. It allocates nothing, so that the smallest heap that runs measures the firmware, not this script."""

    def __init__(self, size=256):  # the board's UART(0, rxbuf=256)
        self.q = bytearray(size)
        self.head = 0  # total bytes read
        self.tail = 0  # total bytes queued
        self.written = 0

    def queue(self, data):
        q = self.q
        n = len(q)
        t = self.tail
        assert t + len(data) - self.head <= n, "queue full: the node stopped reading"
        for i in range(len(data)):
            q[(t + i) % n] = data[i]
        self.tail = t + len(data)

    def readinto(self, buf, nbytes=-1):  # as machine.UART's: at most nbytes (default len(buf)), None if none
        q = self.q
        h = self.head
        k = min(len(buf) if nbytes < 0 else nbytes, self.tail - h)
        if k == 0:
            return None
        for i in range(k):
            buf[i] = q[(h + i) % len(q)]
        self.head = h + k
        return k

    def write(self, data, n=-1):  # (the port's UART.write(buf[, max_len]))
        if n < 0:
            n = len(data)
        self.written += n
        return n


def mount(image):
    """The image's bytes in the heap (on the board: memory-mapped flash) and how many heap bytes they take."""
    import os

    gc.collect()
    before = gc.mem_free()
    rom = bytearray(os.stat(image)[6])
    with open(image, "rb") as f:
        f.readinto(rom)
    gc.collect()
    return rom, before - gc.mem_free()


def main(whole, image):
    # Everything runs inside this function, so that no new module global (a dict resize) lands in the figures.
    gc.collect()
    heap_total = gc.mem_free() + gc.mem_alloc()
    free_start = gc.mem_free()
    rom, image_heap = mount(image) if image else (None, 0)
    # the clock, the GPIO registers and the pins are static on the board (`time`, machine.mem32, machine.Pin(n)
    # returns its pin's C object): their stand-ins are made before the baseline
    clock = F.Clock((1 << 30) - 5000000)
    regs = F.port()
    pins = {}
    for n in (0, 2, 4, 5, 12, 14):  # (slave/pins.py's: checked below)
        pins[n] = F.Pin(regs, n)
    gc.collect()
    free0 = gc.mem_free()
    print("heap_slave qstr base:")  # (the qstr pools then: the host takes their growth out, docs/memory.md)
    micropython.qstr_info()
    if image:
        import vfs

        vfs.mount(vfs.VfsRom(rom), "/rom")  # counted as the firmware's: on the board the mount is made at boot
        sys.path[:] = ["/rom", "/rom/lib"]  # what the board adds; nothing else can supply a firmware module
    import os
    import struct

    from slave import app, pins as P

    hw = {  # as board.hardware() builds it (the PWM objects are the port's, in the heap there too)
        "clock": clock,
        "port": regs,
        "addr": 0,
        "enc_l": (pins[P.ENC_L_A], pins[P.ENC_L_B], P.ENC_L_A, P.ENC_L_B),
        "enc_r": (pins[P.ENC_R_A], pins[P.ENC_R_B], P.ENC_R_A, P.ENC_R_B),
        "pwm_l": F.PWM(),
        "pwm_r": F.PWM(),
        "dir_l": pins[P.DIR_L],
        "dir_r": pins[P.DIR_R],
        "hard": P.HARD_IRQ,
    }
    uart = FakeUart()
    node = host = M = None
    if whole:
        from common import messages as M
        from slave.node import SlaveNode
        from slave.store import Store
        from slave import board  # noqa: F401  (main.py imports it: board.run() builds all this on the board)

        SlaveNode.reraise = True  # a MemoryError must fail the run, not turn into FAILSAFE
        try:
            os.remove("/tmp/ddr-heap-slave.json")
        except OSError:
            pass
        node = SlaveNode(uart, clock, lambda ov: app.build(hw, ov), Store(os, "/tmp/ddr-heap-slave.json"))
        loop = node.loop
        host = M.Encoder()
        speed_fmt = M.FORMATS[M.SET_SPEED]
        uart.queue(host.encode(M.SET_MODE, (M.ARMED, 0), 1))  # ACK_REQ: mode changes must ask for an ACK
        poll = node.poll
    else:
        loop = app.build(hw, None)
        loop.set_setpoints(20.0, -20.0)
        poll = loop.poll
    gc.collect()
    used_built = free0 - gc.mem_free()
    used_peak = used_built
    pin_l = hw["enc_l"][0]
    pin_r = hw["enc_r"][0]
    ha = pin_l.handler
    hr = pin_r.handler
    left = 1 << P.ENC_L_A  # left: A rises with B low, forward
    right = (1 << P.ENC_R_A) | (1 << P.ENC_R_B)  # right: A rises with B high, backward
    low = gc.mem_free()
    for k in range(1, 2001):
        for _ in range(12):  # about 12 counts per tick each way, through the real handlers
            regs[0] = left
            ha(pin_l)
            regs[0] = right
            hr(pin_r)
            regs[0] = 0
        if whole and k % 5 == 0:  # a master's 20 Hz refresh, packed as the node packs its frames (no allocation)
            struct.pack_into(speed_fmt, host.payload, 0, 2000, -2000, 300)
            uart.queue(host.finish(M.SET_SPEED))
        for ms in range(1, 11):  # the main loop polls as often as it can: here every virtual millisecond
            clock.advance_to(10000 * (k - 1) + 1000 * ms)
            poll()
            f = gc.mem_free()
            if f < low:
                low = f
        if k % SAMPLE_TICKS == 0:
            gc.collect()
            f = free0 - gc.mem_free()
            if f > used_peak:
                used_peak = f
    gc.collect()
    used_end = free0 - gc.mem_free()
    w = loop.wheels
    assert w[0].speed > 0 and w[1].speed < 0, (w[0].speed, w[1].speed)
    assert loop.ticks >= 1990 and loop.overruns == 0, (loop.ticks, loop.overruns)
    assert not whole or (node.mode == M.ARMED and uart.written > 1000 * 20), "the node did not arm or answer"
    modules = 0
    for name in sys.modules:
        if name.split(".")[0] in FIRMWARE:
            modules += 1
            # every firmware module came from /rom (a build configured like the ESP8266 sets no __file__: there
            # sys.path, /rom alone, vouches for it)
            where = getattr(sys.modules[name], "__file__", "/rom/")
            assert not image or where.startswith("/rom/"), (name, where)
            print("heap_slave module " + name)  # (the host counts the names these intern: romfs.firmware_names)
    # the heap's block map (one letter a block, F a float): the host counts the floats still alive, which the
    # 64-bit port boxes on the heap and the ESP8266 keeps inside the object (REPR_C): no heap there
    print("heap_slave layout:")
    micropython.mem_info(1)
    print("heap_slave layout end")
    print("heap_slave qstr end:")
    micropython.qstr_info()
    print("heap_slave %s: ok; heap_total=%d free_start=%d image_heap=%d free0=%d used_built=%d used_peak=%d "
          "used_end=%d low_water=%d ticks=%d modules=%d"
          % ("node" if whole else "loop", heap_total, free_start, image_heap, free0, used_built,
             max(used_peak, used_end), used_end, free0 - low, loop.ticks, modules))


main(sys.argv[1] == "node", sys.argv[2] if len(sys.argv) > 2 else None)
