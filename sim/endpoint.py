# The simulated slave as a real serial device: a pty whose other end any pyserial program opens as it would
# /dev/ttyUSB0. Bytes from the host go onto the simulated UART; what the firmware sends comes back out.
#
# Two ways to run it: realtime (for people: `ddr sim serve`, paced to the wall clock), or stepped (for tests: the
# simulation advances only by advance(), plus two control periods whenever host bytes arrive, so that requests
# are answered without a test ever waiting on the wall clock for the robot's own timers).
import os
import select
import threading
import time
import tty

REPLY_TICKS = 2


class PtyEndpoint:
    def __init__(self, sim, realtime=False):
        self.sim = sim
        self.realtime = realtime
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # binary-clean: no echo, no CR/LF translation, no ^C/^S handling
        self.path = os.ttyname(self._slave)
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
        out = self.sim.host_read()
        if out:
            os.write(self._master, out)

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
                wait = 0.005 if self.realtime else None
                ready, _, _ = select.select([self._master, self._wake_r], [], [], wait)
                if self._master in ready:
                    try:
                        data = os.read(self._master, 4096)
                    except OSError:  # no process has the pty open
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
                if self.realtime:
                    target = sim0 + (time.monotonic() - wall0) * 1e6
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
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
