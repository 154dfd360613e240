# Run under `micropython -X heapsize=N`: the whole master (its modules, a MasterNode, a MAX_POINTS-vertex path goal) loads,
# brings a stand-in slave through the boot handshake, follows the path, and prints what it used; or checks that its
# 50 Hz link paths do not allocate (how the figures are read: docs/memory.md, "Master").
# Usage: heap_master.py node|alloc [IMAGE]
#   node:  the figures: "heap_master node: ok; key=value ..." in bytes of the unix port's heap (gc.mem_free
#          differences after gc.collect, from `free0`, the baseline just before the firmware loads): used_modules
#          (imports), used_node (+ the node), used_path (+ a MAX_POINTS-vertex circle while paths.circle builds it: its
#          arrays and the lists they are made from), used_built (+ the goal, its path profiled), used_peak (the
#          largest of the collected samples while it runs), and `helper`: the stand-in slave's own objects, left out
#          of them all.
#          The UART stand-in (its 256-byte ring, like the board's rxbuf) counts as the firmware's. The master as the
#          board runs it with Wi-Fi and a display: the host link (a key, its two clients each streaming POSE at 10 Hz) and the
#          OLED page (on sim/oled_display's SSD1306) are built with the node.
#   node-wired: the same without Wi-Fi and without a display (neither module imported).
#   alloc: the slave link's receive and send paths: Parser.pump of TELEMETRY, SlaveLink.receive of HEARTBEAT and
#          ACK, send_speed and send_heartbeat under micropython.heap_lock(); then SlaveLink.receive of a TELEMETRY
#          frame, whose fixed-point to float conversions allocate on the unix port only, and windows of 220 whole
#          main-loop passes in IDLE, ARMED and RUNNING, each between two heap maps (micropython.mem_info(1)) with GC
#          off, which tests/test_master_upy.py compares: only float blocks may appear.
#   IMAGE: a ROMFS image (`make romfs-master`): mounted at /rom through vfs.VfsRom and the only place firmware may
#          come from; without it the firmware comes from MICROPYPATH (.mpy or .py files).
import gc
import micropython
import struct
import sys

# The stand-in for the clock is built into the board's firmware (time) and costs no heap there: loaded first.
import board_fakes as F
from sim import oled_display as D  # the SSD1306 and its bus (on the board: the frozen driver, and machine's C)


FIRMWARE = ("master", "common")
RUN_TICKS = 250  # 5 s of the goal at 50 Hz
SAMPLE_TICKS = 10

# The heap while a path is built: measured at the end of Path.__init__, its arrays made and the generator's lists
# (of tuples, of coordinates) still alive in its caller. The wrapper is made here, before the baseline;
# measured_circle() sets the globals and puts it in place of Path.__init__ for that one call.
_real_init = None
_free0 = 0
_path_peak = 0
_stage = None


def _measured_init(self, xs, ys, speeds):
    global _path_peak
    _real_init(self, xs, ys, speeds)
    gc.collect()
    _path_peak = _free0 - gc.mem_free()
    print(_stage)
    micropython.mem_info(1)
    print("heap_master layout end")


def measured_circle(paths, pose, free0, stage):
    """paths.circle(1.0) from `pose` (2 cm chords of 6.3 m: capped at the most a path may have), and the heap used
    since free0 as its Path was built, its map printed as `stage`."""
    global _real_init, _free0, _stage
    _real_init = paths.Path.__init__
    _free0 = free0
    _stage = stage
    paths.Path.__init__ = _measured_init
    path = paths.circle(1.0, *pose)
    paths.Path.__init__ = _real_init
    _real_init = None
    return path, _path_peak


class FakeUart:
    """machine.UART(0, rxbuf=256) as the node uses it: what the stand-in slave queues arrives on the next reads;
    what the node writes goes to `sink(data, n)`. Allocation-free."""

    def __init__(self, size=256):
        self.q = bytearray(size)
        self.head = 0
        self.tail = 0
        self.out = bytearray(64)  # a copy of each write (the parser's find() needs a bytearray, not a view)
        self.sink = None
        self.written = 0

    def queue(self, data):
        q = self.q
        n = len(q)
        t = self.tail
        assert t + len(data) - self.head <= n, "queue full: the node stopped reading"
        for i in range(len(data)):
            q[(t + i) % n] = data[i]
        self.tail = t + len(data)

    def readinto(self, buf, nbytes=-1):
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
        out = self.out
        for i in range(n):
            out[i] = data[i]
        self.written += n
        if self.sink is not None:
            self.sink(out, n)
        return n


class Slave:
    """The other end: TELEMETRY at 50 Hz with the wheels at their setpoints (counts integrated from them), ACKs to
    mode changes, CONFIG to GET_CONFIG; ESTOP latches. Built from the firmware's own codec."""

    def __init__(self, M, frame, uart, clock, cpr):
        self.M = M
        self.uart = uart
        self.clock = clock
        self.k = cpr / 6.283185307179586  # counts per rad
        self.tx = M.Encoder()
        self.parser = frame.Parser(self._got, M.SCHEMAS, M.SIZES)
        self.mode = M.FAILSAFE  # as a slave whose master went quiet would be
        self.sp = [0.0, 0.0]  # rad/s
        self.c = [0.0, 0.0]  # counts
        self.frames = [0, 0]  # telemetry sent, master frames heard
        self.fmt = M.FORMATS[M.TELEMETRY]
        for msg_id, vals in ((M.ACK, (0, 0, 0)), (M.CONFIG, (1, 0, 0, 0, 0, 0, 0, 0))):
            tx = self.tx
            tx.encode(msg_id, vals)  # each message length's view, once (in the helper's figure)
        self.telemetry()
        self.uart.head = self.uart.tail  # (that one never arrives)
        uart.sink = self.parser.feed

    def _got(self, msg_id, seq, flags, body, n):
        M = self.M
        self.frames[1] += 1
        if msg_id == M.SET_SPEED:
            self.sp[0] = M.i16(body, 4) * 0.01
            self.sp[1] = M.i16(body, 6) * 0.01
        elif msg_id == M.SET_MODE:
            self.mode = body[4]
            self.sp[0] = self.sp[1] = 0.0
            self.uart.queue(self.tx.encode(M.ACK, (msg_id, seq, M.OK)))
        elif msg_id == M.GET_CONFIG:
            self.uart.queue(self.tx.encode(M.CONFIG, (1, 0, 0, 0, 0, 100, 300, 500)))  # x1 decoding
        elif msg_id == M.ESTOP:
            self.mode = M.ESTOPPED

    def telemetry(self):
        M = self.M
        sp = self.sp
        c = self.c
        if self.mode != M.ARMED:
            sp[0] = sp[1] = 0.0
        c[0] += sp[0] * 0.02 * self.k
        c[1] += sp[1] * 0.02 * self.k
        a = int(sp[0] * 100.0)
        b = int(sp[1] * 100.0)
        tx = self.tx
        t_ms = self.clock.ticks_ms() & 0x3FFFFFFF
        struct.pack_into(self.fmt, tx.payload, 0, t_ms, a, b, a, b, int(c[0]), int(c[1]), 0, 0, self.mode, 0)
        self.uart.queue(tx.finish(M.TELEMETRY))
        self.frames[0] += 1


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


def used(free0, stage=None):
    """Heap used since the baseline, collected; with `stage`, the heap map too (the host counts its floats)."""
    gc.collect()
    u = free0 - gc.mem_free()
    if stage is not None:
        print(stage)  # (a constant: no heap)
        micropython.mem_info(1)
        print("heap_master layout end")
    return u


def run_ms(node, slave, clock, t_ms, until_ms):
    """The main loop polled every virtual millisecond from t_ms to until_ms, the slave's telemetry every 20 ms."""
    while t_ms < until_ms:
        t_ms += 1
        clock.advance_to(1000 * t_ms)
        if t_ms % 20 == 7:
            slave.telemetry()
        node.poll()
    return t_ms


def firmware_modules(image):
    n = 0
    for name in sys.modules:
        if name.split(".")[0] in FIRMWARE:
            n += 1
            # every firmware module came from /rom (a build configured like the ESP8266 sets no __file__: there
            # sys.path, /rom alone, vouches for it)
            where = getattr(sys.modules[name], "__file__", "/rom/")
            assert not image or where.startswith("/rom/"), (name, where)
            print("heap_master module " + name)  # (the host counts the names these intern: romfs.firmware_names)
    return n


def node_run(image, wired=False):
    """wired: the master without Wi-Fi and without a display (no wifi.json, no OLED answering): neither module is
    imported, as on such a board (board.py imports them only to build them)."""
    # Everything runs inside this function, so that no new module global (a dict resize) lands in the figures.
    gc.collect()
    heap_total = gc.mem_free() + gc.mem_alloc()
    free_start = gc.mem_free()
    rom, image_heap = mount(image) if image else (None, 0)
    free0 = gc.mem_free()
    print("heap_master qstr base:")  # (the qstr pools then: the host takes their growth out, docs/memory.md)
    micropython.qstr_info()
    if image:
        import vfs

        vfs.mount(vfs.VfsRom(rom), "/rom")  # counted as the firmware's: on the board the mount is made at boot
        sys.path[:] = ["/rom", "/rom/lib"]  # what the board adds; nothing else can supply a firmware module
    from common import frame
    from common import messages as M
    from master import config, follow, goal, kinematics, odometry, paths, pins, slave_link, store  # noqa: F401
    from master import node as N
    from master import board  # noqa: F401  (main.py imports it: board.run() builds everything below)
    if not wired:
        from common import auth, host_messages  # noqa: F401
        from master import host_link, oled

    used_modules = used(free0, "heap_master layout modules:")
    # the stand-in slave: measured on its own and left out (the board's slave is another board)
    clock = F.Clock((1 << 30) - 3000000)
    uart = FakeUart()
    gc.collect()
    f = gc.mem_free()
    slave = Slave(M, frame, uart, clock, 390)
    gc.collect()
    helper = f - gc.mem_free()
    N.MasterNode.reraise = True  # a MemoryError must fail the run, not turn into a FAULT
    gc.collect()
    f = gc.mem_free()
    client = F.Socket()
    observer = F.Socket()  # the second client the link admits (_MAX_CLIENTS): read-only, streaming too
    listener = F.Listener([observer, client])  # (accepted from the end: `client` first)
    i2c = D.QuietI2c()
    gc.collect()
    helper += f - gc.mem_free()
    node = N.MasterNode(uart, clock, None)
    used_boot = used(free0, "heap_master layout boot:") - helper  # the settings' modules still loaded
    modules_boot = firmware_modules(image)  # (printed: the names they interned stay, romfs.firmware_names)
    config = store = None
    board.unload_settings()  # as board.start() does once the node is built
    if not wired:  # as the board runs it: the host link on Wi-Fi with a key, and the OLED page on its display
        node.host = host_link.HostLink(node, listener, auth.pads(bytes(32)), lambda n: bytes(n), 500, None)
        node.oled = oled.build(D.SimDisplay, i2c)
    used_node = used(free0, "heap_master layout node:") - helper
    t = run_ms(node, slave, clock, 0, 400)  # BOOT: the slave heard, disarmed, its decode mode read
    assert node.mode == N.IDLE, (node.mode, node.fault, slave.frames)
    if not wired:
        t = run_ms(node, slave, clock, t, t + 300)  # (the link looks for a new connection every 250 ms)
        assert node.host.clients == 2 and node.oled.refreshes > 0, node.host.clients
        stream = bytearray(frame.MAX_WIRE)
        w = frame.encode(0x43, 0, bytes((10,)), 1, M.SCHEMAS[0x43], stream, 0, 0)  # STREAM (host_messages)
        client.feed(bytes(stream[:w]))  # each client asks for 10 Hz telemetry (its frames are the helper's)
        observer.feed(bytes(stream[:w]))
        stream = None
        t = run_ms(node, slave, clock, t, t + 100)
        assert [c.rate_hz for c in node.host.conns] == [10, 10], node.host.frames
    node.arm()
    t = run_ms(node, slave, clock, t, t + 200)
    assert node.mode == N.ARMED and slave.mode == M.ARMED, (node.mode, node.fault, slave.mode)
    path, used_path = measured_circle(paths, node.pose(), free0, "heap_master layout path:")
    used_path -= helper
    assert path.n == paths.MAX_POINTS, path.n
    g = node.planner.curve(node.pose(), path, "circle")
    assert node.go(g) == M.OK
    path = None
    used_built = used(free0, "heap_master layout built:") - helper
    used_peak = used_built
    low = gc.mem_free()
    for k in range(RUN_TICKS // SAMPLE_TICKS):
        t = run_ms(node, slave, clock, t, t + 20 * SAMPLE_TICKS)
        f = gc.mem_free()
        if f < low:
            low = f
        u = used(free0) - helper
        if u > used_peak:
            used_peak = u
    used_end = used(free0) - helper
    assert node.mode == N.RUNNING and node.crashes == 0 and node.overruns == 0, (node.mode, node.fault)
    s = g.legs[len(g.legs) - 1].s
    assert s > 4.0, s  # most of the way round (6.3 m)
    g = None
    used_replan = 0
    if not wired:  # a host's CURVE frame while the goal runs: the heap while the new path is built, the old alive
        path, used_replan = measured_circle(paths, node.pose(), free0, "heap_master layout replan:")
        used_replan -= helper
        assert node.go(node.planner.curve(node.pose(), path, "circle")) == M.OK
        path = None
        t = run_ms(node, slave, clock, t, t + 200)
        assert node.mode == N.RUNNING and node.crashes == 0, (node.mode, node.fault)
    assert node.link.telemetry >= RUN_TICKS, node.link.telemetry
    if not wired:
        assert client.written > 40 * 30 and observer.written > 40 * 30, (client.written, observer.written)
        assert i2c.writes > 0
    modules = firmware_modules(image)
    gc.collect()
    # the heap's block map (one letter a block, F a float): the host counts the floats still alive, which the
    # 64-bit port boxes on the heap and the ESP8266 keeps inside the object (REPR_C): no heap there
    print("heap_master layout:")
    micropython.mem_info(1)
    print("heap_master layout end")
    print("heap_master qstr end:")
    micropython.qstr_info()
    print("heap_master node%s: ok; heap_total=%d free_start=%d image_heap=%d free0=%d helper=%d used_modules=%d "
          "used_boot=%d used_node=%d used_path=%d used_replan=%d used_built=%d used_peak=%d used_end=%d low_water=%d ticks=%d "
          "modules_boot=%d modules=%d path_n=%d" % ("-wired" if wired else "", heap_total, free_start, image_heap, free0,
                                                   helper, used_modules, used_boot, used_node, used_path, used_replan,
                          used_built, max(used_peak, used_end), used_end, free0 - low - helper, node.ticks,
                          modules_boot, modules,
                          paths.MAX_POINTS))


class IntSink:
    """Integer-only callbacks, as bound methods made once (a closure called with its five arguments and two cells
    would take its argument array from the heap: py/objclosure.c)."""

    def __init__(self, M):
        self.M = M
        self.frames = 0
        self.total = 0

    def frame(self, msg_id, seq, flags, body, n):  # the parser's path alone
        self.total += self.M.u16(body, 16) + body[28]
        self.frames += 1

    def counts(self, c_l, c_r):  # what the odometry is handed
        self.total += c_l - c_r


def alloc_run():
    from common import frame
    from common import messages as M
    from master.slave_link import SlaveLink

    clock = F.Clock((1 << 30) - 3000000)
    uart = FakeUart(1024)
    slave = Slave(M, frame, uart, clock, 390)
    one = bytearray(1)
    ints = IntSink(M)
    link = SlaveLink(uart, clock, ints.counts, None)
    parser = frame.Parser(ints.frame, M.SCHEMAS, M.SIZES)
    hb = M.Encoder()
    hb_fmt = M.FORMATS[M.HEARTBEAT]
    # a first frame of each kind before the checks (its fixed-point formats loaded)
    link.send_speed(0, 0, 100)
    link.send_heartbeat(0, 0, 0, 0)
    slave.mode = M.ARMED
    slave.sp[0] = 12.5
    slave.sp[1] = -7.25
    for _ in range(4):
        slave.telemetry()
    while link.receive(True):
        pass
    assert link.telemetry == 4, link.telemetry

    # 1. Parser.pump of TELEMETRY frames, the receive loop's own work, under heap_lock
    for _ in range(5):
        slave.telemetry()
    reads = 0
    readinto = uart.readinto  # a bound method is made once, as SlaveLink does
    micropython.heap_lock()
    try:
        for _ in range(20):
            reads += parser.pump(readinto, one, 16, True)
    finally:
        micropython.heap_unlock()
    # (an exception in the sink, a MemoryError too, would be caught by the parser and counted as rejected)
    assert ints.frames == 5 and parser.rejected() == 0, (ints.frames, parser.rejected())

    # 2. SlaveLink.receive of HEARTBEAT and ACK frames (integers only), under heap_lock
    struct.pack_into(hb_fmt, hb.payload, 0, 12345, M.ARMED, 0, 7)
    uart.queue(hb.finish(M.HEARTBEAT))
    link.request(M.SET_MODE, (M.ARMED, 0))
    link.flush()
    uart.queue(slave.tx.encode(M.ACK, (M.SET_MODE, link._req_seq, M.OK)))
    micropython.heap_lock()
    try:
        while link.receive(True):
            pass
    finally:
        micropython.heap_unlock()
    assert link.last_err == 7 and link.req_state == 1 and link.parser.rejected() == 0, (link.last_err, link.req_state)

    # 3. SET_SPEED and HEARTBEAT sent, under heap_lock
    w0 = uart.written
    micropython.heap_lock()
    try:
        for k in range(10):
            link.send_speed(1234 + k, -1234 - k, 100)
            link.send_heartbeat(100000 + k, 2, 0, 0)
    finally:
        micropython.heap_unlock()
    assert uart.written - w0 == 10 * (15 + 16), uart.written - w0
    assert slave.frames[1] >= 20

    # 4. SlaveLink.receive of a TELEMETRY frame: its i16 * 0.01 conversions box floats on the unix port (not on the
    #    ESP8266): GC off, the heap map before and after, compared by the host test
    slave.sp[0] = 12.5
    slave.sp[1] = -7.25
    slave.telemetry()
    t0 = link.telemetry
    gc.collect()
    gc.disable()
    print("heap_master telemetry before:")
    micropython.mem_info(1)
    while link.receive(True):
        pass
    print("heap_master telemetry after:")
    micropython.mem_info(1)
    gc.enable()
    assert link.telemetry == t0 + 1 and link.parser.rejected() == 0, (link.telemetry, t0)
    assert abs(link.speed[0] - 12.5) < 1e-9 and abs(link.speed[1] + 7.25) < 1e-9, link.speed
    print("heap_master alloc: ok; pump_bytes=%d telemetry=%d" % (reads, link.telemetry))


def window(name, node, slave, clock, t_ms, passes):
    """`passes` main-loop passes with GC off between two heap maps: what they left on the heap (the host test
    classifies the new blocks), and how many passes allocated at all (mem_alloc grew)."""
    before = "heap_master window %s before:" % name  # (made here: a string made between the maps would show)
    after = "heap_master window %s after:" % name
    allocating = 0
    ticks = node.ticks
    gc.collect()
    gc.disable()
    print(before)
    micropython.mem_info(1)
    for _ in range(passes):
        t_ms += 1
        clock.advance_to(1000 * t_ms)
        if t_ms % 20 == 7:
            slave.telemetry()
        a = gc.mem_alloc()
        node.poll()
        if gc.mem_alloc() != a:
            allocating += 1
    print(after)
    micropython.mem_info(1)
    gc.enable()
    print("heap_master window %s: passes=%d ticks=%d allocating=%d" % (name, passes, node.ticks - ticks, allocating))
    return t_ms


def passes_run():
    """The node's main-loop passes in IDLE, ARMED and RUNNING (a MAX_POINTS-vertex circle), one window each."""
    from common import frame
    from common import messages as M
    from master import goal, node as N, paths

    from common import auth, host_messages as H
    from master import host_link, oled

    clock = F.Clock((1 << 30) - 3000000)
    uart = FakeUart()
    slave = Slave(M, frame, uart, clock, 390)
    N.MasterNode.reraise = True
    node = N.MasterNode(uart, clock, None)
    client = F.Socket()  # with the host link streaming to a client and the OLED refreshing, as on the board
    node.host = host_link.HostLink(node, F.Listener([client]), auth.pads(bytes(32)), lambda n: bytes(n), 500, None)
    i2c = D.QuietI2c()
    node.oled = oled.build(D.SimDisplay, i2c)
    t = run_ms(node, slave, clock, 0, 400)
    assert node.mode == N.IDLE, node.mode
    stream = bytearray(frame.MAX_WIRE)
    client.feed(bytes(stream[:frame.encode(H.STREAM, 0, bytes((10,)), 1, M.SCHEMAS[H.STREAM], stream, 0, 0)]))
    t = run_ms(node, slave, clock, t, t + 1100)  # every frame the client gets sent once (each length's view made)
    assert node.host.conns[0].rate_hz == 10
    w0, p0 = client.written, i2c.writes
    t = window("IDLE", node, slave, clock, t, 220)
    assert client.written > w0 and i2c.writes > p0, (client.written, i2c.writes)  # streaming and refreshing
    node.arm()
    t = run_ms(node, slave, clock, t, t + 200)
    assert node.mode == N.ARMED
    t = window("ARMED", node, slave, clock, t, 220)
    node.go(node.planner.curve(node.pose(), paths.circle(1.0, *node.pose()), "circle"))
    t = run_ms(node, slave, clock, t, t + 100)
    t = window("RUNNING", node, slave, clock, t, 220)
    assert node.mode == N.RUNNING and node.crashes == 0, (node.mode, node.fault)
    print("heap_master passes: ok")


if sys.argv[1] in ("node", "node-wired"):
    node_run(sys.argv[2] if len(sys.argv) > 2 else None, sys.argv[1] == "node-wired")
elif sys.argv[1] == "alloc":
    alloc_run()
    passes_run()
else:
    raise SystemExit("usage: heap_master.py node|alloc [IMAGE]")
