# The simulated master board: its firmware (master.node, unchanged) on a simulated clock, UART and one CPU.
#
# The master has no encoders, so its CPU carries only its main loop: each pass costs its calibrated board time
# (sim/cpu.py, the master_* paths of sim/cpu_costs.json): the tick (the position loop for the controller in use, or
# the loop idling), each byte read, each frame handled, each frame written. Passes with nothing to do (no byte
# waiting, the tick not due) are fast-forwarded, never beyond `horizon` (what is known of the line from the slave).
import math
import os

from common import auth
from common import messages as M
from master.host_link import HostLink
from master.node import RUNNING, MasterNode
from sim.cpu import CpuAccount, board_costs
from sim.hal import SimClock
from sim.uart import SimUart

BACKGROUND_STEP_US = 1000.0  # with a host link or a display, idle passes are fast-forwarded at most this far
START_TICKS = (1 << 30) - 2_000_000  # its own clock, 1 s away from the slave's: they never share a phase
_RX_PATH = {M.TELEMETRY: "master_rx_TELEMETRY", M.HEARTBEAT: "master_rx_HEARTBEAT", M.ACK: "master_rx_ACK"}
# the host link's work, from its counters: socket reads, HMAC checks, frames handled (whatever their result, and
# frames its parsers rejected), frames sent, goals planned
_HOST_PATHS = ("master_host_read", "master_host_auth", "master_host_rx", "master_host_tx", "master_host_plan")
_TX_PATH = {M.SET_SPEED: "master_tx_SET_SPEED", M.HEARTBEAT: "master_tx_HEARTBEAT"}


class MasterSim:
    def __init__(self, rx_line, tx_line, config=None, cpu="central", cpu_factor=1.0, start_ticks_us=START_TICKS,
                 exact_passes=False, listener=None, key=None, oled=False):
        """rx_line: the slave's line to the master; tx_line: the master's to the slave (sim.uart.UartLine).
        listener: the host link's listening socket (sim/net.py), key: its link key (None: read-only); oled: an
        SSD1306 on the I2C bus (its panel's RAM: self.i2c.ram)."""
        self.clock = SimClock(start_ticks_us)
        self.rx = rx_line
        self.uart = SimUart(self.clock, rx_line, tx_line)
        self.config = dict(config or {})
        self.node = MasterNode(self.uart, self.clock, self.config)
        self.host = None
        if listener is not None:
            # nonces from os.urandom, as on the board: seeded ones would repeat from run to run, and a session
            # recorded on one run would replay on the next
            self.host = HostLink(self.node, listener, None if key is None else auth.pads(key), os.urandom,
                                 self.node.cfg["host_timeout_ms"], None)
            self.node.host = self.host
        self.i2c = None
        if oled:
            from sim import oled_display  # (first: under CPython it provides framebuf)
            from master import oled as page

            self.i2c = oled_display.SimI2c()
            self.node.oled = page.build(oled_display.SimDisplay, self.i2c)
        self.costs = board_costs(cpu, cpu_factor)
        self.cpu = CpuAccount(self.costs)
        self.exact_passes = exact_passes
        self.t_us = 0.0
        self._bg_next = 0.0
        # how late the ticks started (us after they were due) since the last cpu_reset: most, sum, count, over 8 ms
        # (running figures, not a list: `ddr sim serve` runs for as long as it is left)
        self._late = [0.0, 0.0, 0, 0]
        self.last_tick_us = 0.0
        self._frames = []
        parser = self.node.link.parser
        handle = parser.on_frame

        def counted(msg_id, seq, flags, body, n):
            self._frames.append(msg_id)
            handle(msg_id, seq, flags, body, n)

        parser.on_frame = counted

    def next_due_us(self):
        return float(self.clock.to_sim_us(self.node.next_due()))

    def run_until(self, t_us, horizon_us=float("inf")):
        """Passes until the next would start at or after t_us (at least one). Returns the ticks run."""
        ticks = 0
        while True:
            if self._pass(horizon_us):
                ticks += 1
            if self.t_us >= t_us:
                return ticks

    def _pass(self, horizon):
        t = self.t_us
        due = self.next_due_us()
        cpu = self.cpu
        if t < due and not self.exact_passes:
            arrive = self.rx.next_arrival()
            until = min(due, arrive, horizon)
            if self.node.host is not None or self.node.oled is not None:  # their work is done in idle passes
                if t >= self._bg_next:
                    self._bg_next = t + BACKGROUND_STEP_US
                    until = t  # this one runs
                else:
                    until = min(until, self._bg_next)
            if until > t:
                per = self.costs["master_pass_idle"]
                k = max(1, math.ceil((until - t) / per - 1e-9))
                cpu.passes += k
                self.t_us = t + k * per
                return False
        self.clock.advance_to(max(self.clock.now_us, math.ceil(t)))
        uart = self.uart
        uart.reads = uart.bytes_in = 0
        uart.writes.clear()
        self._frames.clear()
        node = self.node
        running = node.mode == RUNNING  # (a tick that ends the goal ran the follower all the same)
        host = self.host
        if host is not None:
            h0 = (host.reads, host.checked, host.handled, host.sent, host.planned)
        node.oled_unit = 0
        ticked = node.poll()
        cpu.passes += 1
        cpu.polled += 1
        c = cpu.charge
        if ticked:
            late = self._late
            late[0] = max(late[0], t - due)
            late[1] += t - due
            late[2] += 1
            late[3] += t - due > 8000.0
            work = c("master_tick_" + node.follower.name if running or node.mode == RUNNING else "master_tick_idle")
        else:
            work = self.costs["master_pass_idle"]
        if uart.bytes_in:
            work += c("rx_byte", uart.bytes_in)
        for msg_id in self._frames:
            work += c(_RX_PATH.get(msg_id, "master_rx_ACK"))
        for msg_id in uart.writes:
            work += c(_TX_PATH.get(msg_id, "tx_ACK"))
        if node.oled_unit:
            unit = node.oled_unit  # (master.oled's LINE, PAGE, DRAW, INIT)
            if unit == 1:
                work += c("master_oled_line")
            elif unit == 3:
                work += c("master_oled_draw")
            elif unit == 4:
                work += c("master_oled_init") + c("master_oled_init_i2c")
            else:
                work += c("master_oled_page") + c("master_oled_i2c")
        if host is not None:
            now = (host.reads, host.checked, host.handled, host.sent, host.planned)
            for path, a, b in zip(_HOST_PATHS, h0, now):
                if b > a:
                    work += c(path, b - a)
        work += uart.wait_us
        uart.wait_us = 0.0
        if ticked:
            self.last_tick_us = t
        self.t_us = t + work
        return ticked

    def cpu_report(self):
        elapsed = self.t_us - self.cpu.t0
        main = self.cpu.main_load_us()
        return {"elapsed_s": elapsed * 1e-6, "load_percent": 100.0 * main / elapsed if elapsed else 0.0,
                "by_path_percent": {k: 100.0 * v / elapsed for k, v in sorted(self.cpu.main_us.items())}
                if elapsed else {}, "passes": self.cpu.passes, "polled": self.cpu.polled,
                "tick_late_max_us": self._late[0],
                "tick_late_mean_us": self._late[1] / self._late[2] if self._late[2] else 0.0,
                "ticks_late_over_8ms": self._late[3], "ticks": self._late[2]}

    def cpu_reset(self):
        self.cpu.reset(self.t_us)
        self._late = [0.0, 0.0, 0, 0]
