# The simulated boards as real devices. PtyEndpoint: the slave on a pty whose other end any pyserial program opens
# as it would /dev/ttyUSB0 (bytes from the host go onto the simulated UART; what the firmware sends comes back out).
# RobotServer: the whole robot, its master's host link on a localhost TCP port (socket://127.0.0.1:PORT).
#
# PtyEndpoint runs two ways: realtime (for people: `ddr sim serve`, paced to the wall clock), or stepped (for tests:
# the simulation advances only by advance(), plus two control periods whenever host bytes arrive, so that requests
# are answered without a test ever waiting on the wall clock for the robot's own timers). Neither ever blocks on a
# host that reads nothing: what the pty cannot take is dropped and counted, as a real UART's bytes would be.
import errno
import fcntl
import os
import select
import threading
import time
import tty

REPLY_TICKS = 2


class PtyEndpoint:
    def __init__(self, sim, realtime=False, speed=1.0, tcp_port=None):
        """tcp_port: also serve the UART on this localhost port (0: any free one; .tcp.url says which)."""
        self.sim = sim
        self.realtime = realtime
        self.speed = speed
        self.tcp = None if tcp_port is None else TcpSlaveEndpoint(sim, tcp_port)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # binary-clean: no echo, no CR/LF translation, no ^C/^S handling
        self.path = os.ttyname(self._slave)
        fl = fcntl.fcntl(self._master, fcntl.F_GETFL)
        fcntl.fcntl(self._master, fcntl.F_SETFL, fl | os.O_NONBLOCK)  # a host that reads nothing never stalls us
        self.dropped = 0  # bytes the pty had no room for
        self._wake_r, self._wake_w = os.pipe()  # advance() and close() wake the endpoint's thread through it
        self._lock = threading.Lock()
        self._requests = []
        self._running = False
        self._thread = None
        self.error = None

    def start(self):
        self._running = True
        self._thread = threading.Thread(target=self._run, name="ddr-sim-pty", daemon=True)
        self._thread.start()
        return self.path

    def advance(self, seconds, timeout_s=60.0):
        """Stepped mode: run the simulation `seconds` further; returns when done."""
        done = threading.Event()
        with self._lock:
            self._requests.append((seconds, done))
        os.write(self._wake_w, b"x")
        if not done.wait(timeout_s):
            raise RuntimeError("the simulated slave did not advance (endpoint stopped?)")
        if self.error:
            raise RuntimeError("the simulated slave crashed: " + self.error)

    def _flush_out(self):
        """The slave's bytes to the pty and to the TCP client both (one UART: each drops what it cannot take)."""
        out = self.sim.host_read()
        if not out:
            return
        if self.tcp is not None:
            self.tcp.take(out)
        try:
            n = os.write(self._master, out)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno != errno.EIO:  # EIO: nobody has the pty open; the bytes go nowhere, as on a wire
                raise
            n = 0
        self.dropped += len(out) - n

    def _run_for(self, seconds):
        end = self.sim.t_us + seconds * 1e6
        while self.sim.t_us < end:
            self.sim.step()
            self._flush_out()

    def _run(self):
        wall0 = time.monotonic()
        sim0 = self.sim.t_us
        try:
            while self._running:
                wait = 0.005 if self.realtime or self.tcp is not None else None
                ready, _, _ = select.select([self._master, self._wake_r], [], [], wait)
                if self._master in ready:
                    try:
                        data = os.read(self._master, 4096)
                    except OSError:  # no process has the pty open (or nothing to read after all)
                        data = b""
                    if data:
                        self.sim.host_write(data)
                        if not self.realtime:
                            for _ in range(REPLY_TICKS):
                                self.sim.step()
                            self._flush_out()
                if self._wake_r in ready:
                    os.read(self._wake_r, 64)
                    with self._lock:
                        todo, self._requests = self._requests, []
                    for seconds, done in todo:
                        self._run_for(seconds)
                        done.set()
                if self.tcp is not None and self.tcp.pump() and not self.realtime:
                    for _ in range(REPLY_TICKS):  # (stepped: a TCP client's bytes are answered as the pty's are)
                        self.sim.step()
                    self._flush_out()
                if self.realtime:
                    target = sim0 + (time.monotonic() - wall0) * self.speed * 1e6
                    while self.sim.t_us < target:
                        self.sim.step()
                    self._flush_out()
        except Exception as exc:  # reported to whoever waits on advance(); the endpoint stops
            self.error = "%s: %s" % (type(exc).__name__, exc)
            with self._lock:
                for _, done in self._requests:
                    done.set()

    def close(self):
        self._running = False
        if self._thread is not None:
            os.write(self._wake_w, b"q")
            self._thread.join(timeout=5.0)
        if self.tcp is not None:
            self.tcp.close()
        close = getattr(self.sim, "close", None)  # (its temporary settings folder)
        if close is not None:
            close()
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass


class RobotServer:
    """The whole simulated robot (sim.robot_sim.RobotSim built with a sim.net.TcpListener) in real time, scaled by
    `speed`, on a thread of its own. on_step(robot) runs after each slice (the OLED page's PNG)."""

    SLICE_S = 0.01  # simulated seconds per step of the pacing loop

    def __init__(self, robot, speed=1.0, on_step=None):
        self.robot = robot
        self.speed = speed
        self.on_step = on_step
        self.error = None
        self.behind_s = 0.0  # how far simulated time lags the (scaled) wall clock: the simulator too slow
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ddr-sim-robot", daemon=True)

    def start(self):
        self._thread.start()

    def _run(self):
        r = self.robot
        wall0 = time.monotonic()
        sim0 = r.t_us
        try:
            while not self._stop.is_set():
                target = sim0 + (time.monotonic() - wall0) * self.speed * 1e6
                if r.t_us < target:
                    r.run(min(self.SLICE_S, (target - r.t_us) * 1e-6 + 1e-6))
                    if self.on_step is not None:
                        self.on_step(r)
                    self.behind_s = max(0.0, (target - r.t_us) * 1e-6)
                else:
                    self._stop.wait(min(0.005, (r.t_us - target) * 1e-6 / self.speed))
        except Exception as exc:  # reported by whoever waits on the server
            self.error = "%s: %s" % (type(exc).__name__, exc)

    def alive(self):
        return self._thread.is_alive()

    def join(self, timeout):
        self._thread.join(timeout)

    def close(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)


class TcpSlaveEndpoint:
    """The simulated slave's UART on a localhost TCP port as well (socket://127.0.0.1:PORT), for tools that take
    a pyserial URL: one client at a time; what it cannot take is dropped. It shares the one UART with the pty:
    both get every byte the slave sends, and what both send reaches the slave interleaved. Driven by a PtyEndpoint's thread: call
    pump() after each step (it moves bytes both ways, never blocking)."""

    def __init__(self, sim, port=0):
        from sim.net import TcpListener

        self.sim = sim
        self.listener = TcpListener(port)
        self.port = self.listener.port
        self.url = "socket://127.0.0.1:%d" % self.port
        self.conn = None
        self.dropped = 0
        self._buf = bytearray(4096)

    def take(self, out):
        """Bytes the slave sent: to the TCP client if one is connected (False: nobody is)."""
        c = self.conn
        if c is None:
            return False
        try:
            n = c.write(out)
        except OSError:  # the client went away
            c.close()
            self.conn = None
            return False
        self.dropped += len(out) - (n or 0)
        return True

    def pump(self):
        """A waiting client accepted, its bytes onto the slave's line. Returns how many came."""
        if self.conn is None:
            try:
                self.conn = self.listener.accept()[0]
            except OSError:
                return 0
            self.conn.setblocking(False)  # (an accepted socket starts blocking)
        n = self.conn.readinto(self._buf)
        if n == 0:
            self.conn.close()
            self.conn = None
        elif n:
            self.sim.host_write(bytes(self._buf[:n]))
        return n or 0

    def close(self):
        if self.conn is not None:
            self.conn.close()
        self.listener.close()


class UartTap:
    """A read-only pty that carries a copy of every frame written on the UART lines given (for `ddr monitor`):
    each send() is one whole frame, so two lines' frames interleave frame by frame (`ddr sim serve --robot --pty`
    gives each direction a tap of its own: one sender's modes and sequence numbers per pty). Nothing typed into it reaches
    the boards (the master holds the slave's only receiving UART). Bytes the pty has no room for are dropped."""

    def __init__(self, *lines):
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        fl = fcntl.fcntl(self._master, fcntl.F_GETFL)
        fcntl.fcntl(self._master, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        self.path = os.ttyname(self._slave)
        self.dropped = 0
        for line in lines:
            self._wrap(line)

    def _wrap(self, line):
        send = line.send

        def tapped(data, t_us):
            send(data, t_us)
            try:
                n = os.write(self._master, bytes(data))
            except OSError:  # full (BlockingIOError), or nobody has it open (EIO)
                n = 0
            self.dropped += len(data) - n

        line.send = tapped

    def drain(self):
        """What was typed into the pty: read and thrown away, so the pty's input never fills."""
        try:
            while os.read(self._master, 4096):
                pass
        except OSError:
            pass

    def close(self):
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class OledPng:
    """The simulated master's OLED panel (its SSD1306's RAM, as the panel lights it) written as a PNG whenever it
    changed."""

    def __init__(self, path, i2c):
        from sim import oled_display

        self.path = path
        self.i2c = i2c
        self._png = oled_display.write_png
        self._last = None
        self.writes = 0

    def update(self, robot=None):
        ram = self.i2c.picture()
        if ram != self._last:
            self._last = ram
            self._png(self.path, ram)
            self.writes += 1
