# The master's main loop: modes, the position loop at its rate, the slave link's rules, and stopping on every fault.
#
# Modes: BOOT (until the slave is heard, disarmed and its decode mode known) -> IDLE (slave disarmed) -> arm() ->
# ARMED (slave armed, wheels commanded to zero) -> go(goal) -> RUNNING -> the goal is reached, or stop() -> ARMED.
# Any fault (the slave unheard for _LOST_MS, the slave in FAILSAFE or ESTOP, a slave reboot, a refused or unanswered
# mode change, an exception in the loop) drops the goal, commands zero, and leaves FAULT with the reason in `fault`;
# clear() goes back through BOOT. estop() latches the slave's ESTOP; clear() releases it.
# The loop is the slave's in style: poll() never raises, it runs the tick when due and otherwise reads the UART;
# everything sent goes out in the tick's pass. docs/tracking.md has the timing.
import math

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):  # type: ignore[misc]
        return x

from common import messages as M
from master.follow import Follower
from master.goal import DONE, STUCK, Planner
from master.kinematics import Geometry
from master.odometry import Odometry
from master.slave_link import ACKED, PENDING, REFUSED, RX_BYTES_PER_PASS, SlaveLink

# master modes (their names live with the host tools: ddr.protocol.MASTER_MODES, MASTER_FAULTS)
BOOT = 0
IDLE = 1
ARMED = 2
RUNNING = 3
FAULT = 4
ESTOP = 5
# fault reasons
F_NONE = 0
F_SLAVE_LOST = 1  # no telemetry for _LOST_MS
F_SLAVE_FAILSAFE = 2  # the slave stopped on its own (its link watchdog)
F_SLAVE_ESTOP = 3
F_SLAVE_RESET = 4  # the slave rebooted under us
_F_REFUSED = const(5)  # the slave refused a mode change
_F_NO_ACK = const(6)  # a mode change went unanswered
_F_CRASH = const(7)  # the master's loop raised
F_STUCK = 8  # a leg of the goal made no progress for 3 s (goal.py)
# (The names no other module reads are private consts: a module global costs the board RAM.)
_LOST_MS = const(200)  # ten telemetry frames missed
_HEARTBEAT_TICKS = const(10)  # 5 Hz at 50 Hz
# The host link's reads and the OLED's units of work run in passes that leave at least this much before the next
# tick (board us; docs/cpu.md): a read with an HMAC check and a frame handled (late by a little if a frame needs
# more: the tick is late, never skipped), and a display unit (a half line composed or drawn, up to ~2.4 ms, or half
# a page sent, ~2.3 ms central, ~3.2 ms pessimistic; docs/oled.md). The display's units do not wait for a pass that
# read nothing from the slave, as the host link's roomy reads do (while the robot drives nearly every pass reads a
# few of its bytes), only for one that emptied the UART's ring: the 256 bytes it holds are 22 ms of the line, seven
# times the longest unit, and a pass that read its fill leaves the rest waiting.
_HOST_US = const(3000)
_OLED_US = const(3000)
# A pass handles every frame its read completes only when the tick is at least this far (two TELEMETRY frames at the
# pessimistic end, ~10 ms, and some): nearer, one frame a pass, so that the tick is not held (docs/host-link.md)
_FRAMES_US = const(12000)


class MasterNode:
    reraise = False  # tests: poll() re-raises instead of faulting

    def __init__(self, uart, clock, overrides):
        from master import config  # (boot only: board.start() drops it once the node is built)

        self.clock = clock
        cfg = config.merged(overrides)
        self.cfg = cfg
        self.geometry = Geometry(cfg["wheel_radius_l_m"], cfg["wheel_radius_r_m"], cfg["wheel_separation_m"])
        self.w_max = cfg["w_max_rad_s"]
        self.odometry = Odometry(self.geometry, cfg["encoder_lines"])  # x1 until the slave says its mode
        self.odometry.set_limit(self.w_max, 0.02)
        self.follower = Follower(cfg, self.geometry, self.w_max, cfg["wheel_accel_rad_s2"])
        self.planner = Planner(self.geometry, self.w_max, cfg["wheel_decel_rad_s2"], cfg["corner_radius_m"])
        self.link = SlaveLink(uart, clock, self.odometry.update, self.odometry.resync)
        self.period_us = 1000000 // cfg["loop_hz"]
        self.dt = 1.0 / cfg["loop_hz"]
        self._next = clock.ticks_add(clock.ticks_us(), self.period_us)
        self._t0 = clock.ticks_ms()
        self.mode = BOOT
        self.fault = F_NONE
        self.goal = None
        self.goals_done = 0
        self.ticks = 0
        self.overruns = 0
        self.crashes = 0
        self.scale = 1.0  # last factor the wheel bound put on (v, w)
        self._body = [0.0, 0.0]  # (v, w) wanted
        self._wheels = [0.0, 0.0]  # rad/s commanded
        self._estop = 0  # ESTOP frames still to send
        self._want = -1  # slave mode being requested (-1: none)
        self._boot_step = 0
        self._clearing = False
        self.host = None  # master.host_link.HostLink, when the board has Wi-Fi
        self.oled = None  # master.oled's status page, when a display answered
        self.oled_unit = 0  # what its last step did (master.oled: NOTHING, LINE, PAGE, DRAW; the simulator charges it)

    # commands (the host link calls these; each returns an ACK result) -----------------------------------------

    def arm(self):
        if self.mode != IDLE:
            return M.BAD_STATE
        self._want = M.ARMED
        self.link.request(M.SET_MODE, (M.ARMED, 0))
        return M.OK

    def disarm(self):
        if self.mode not in (ARMED, RUNNING):
            return M.BAD_STATE
        self.goal = None
        self._want = M.DISARMED
        self.link.request(M.SET_MODE, (M.DISARMED, 0))
        self.mode = IDLE
        return M.OK

    def go(self, goal):
        """Start a goal (a master.goal.Goal from self.planner) from the present pose."""
        if self.mode != ARMED and self.mode != RUNNING:
            return M.BAD_STATE
        self.goal = goal
        self.mode = RUNNING
        return M.OK

    def stop(self):
        if self.mode == RUNNING:
            self.goal = None
            self.mode = ARMED
        return M.OK

    def estop(self):
        self.goal = None
        self._estop = 3  # sent in the next three ticks: a lost frame must not lose the stop
        self.mode = ESTOP
        self.fault = F_NONE  # an operator's stop, not a fault of its own
        return M.OK

    def clear(self):
        """After a fault or an ESTOP: back through BOOT (the slave is disarmed, ESTOP released)."""
        if self.mode != FAULT and self.mode != ESTOP:
            return M.BAD_STATE
        self.fault = F_NONE  # (ESTOP frames still due go out first: BOOT waits for them)
        self.mode = BOOT
        self._boot_step = 0
        self._clearing = True
        return M.OK

    def rehandshake(self):
        """After the slave's configuration changed (its decode mode with it): back through BOOT's handshake."""
        if self.mode == IDLE:
            self.mode = BOOT
            self._boot_step = 1

    def pose(self):
        o = self.odometry
        return o.x, o.y, o.heading()

    # the main loop --------------------------------------------------------------------------------------------

    def poll(self):
        """One main-loop pass; returns True when it ran the tick. Never raises."""
        try:
            clock = self.clock
            slack = clock.ticks_diff(self._next, clock.ticks_us())
            if slack <= 0:
                self._tick()
                return True
            busy = self.link.receive(slack < _FRAMES_US)
            slack = clock.ticks_diff(self._next, clock.ticks_us())
            # the host link is asked even in a pass that read the slave: while the robot drives such passes may be
            # all there is between ticks, and its sockets must still be read at least every 100 ms (host_link.py)
            if self.host is not None and self.host.poll(not busy and slack >= _HOST_US):
                return False
            if self.oled is not None and slack >= _OLED_US and busy < RX_BYTES_PER_PASS:
                self.oled_unit = self.oled.step(self)
            return False
        except Exception:
            if self.reraise:
                raise
            self.crashes += 1
            self._fail(_F_CRASH)
            return True

    def next_due(self):
        return self._next

    def _fail(self, reason):
        self.goal = None
        if self.mode != ESTOP:
            self.mode = FAULT
            self.fault = reason

    def _tick(self):
        # (one method: each def costs the board RAM, so the link's rules, BOOT's handshake, the answer to a mode
        # change and the drive are its sections, in that order)
        clock = self.clock
        now = clock.ticks_us()
        self._next = clock.ticks_add(self._next, self.period_us)
        if clock.ticks_diff(self._next, now) <= 0:  # a whole period late: count it, start again from now
            self.overruns += 1
            self._next = clock.ticks_add(now, self.period_us)
        self.ticks += 1
        link = self.link
        # the link's rules (the slave never heard: BOOT waits)
        s = link.mode
        mode = self.mode
        if s < 0:
            pass
        elif link.age_ms() > _LOST_MS:
            if mode != BOOT and mode != FAULT:
                self._fail(F_SLAVE_LOST)
        elif mode == ESTOP:
            pass
        elif s == M.ESTOPPED and mode != BOOT:
            self.goal = None
            self.mode = ESTOP
            self.fault = F_SLAVE_ESTOP
        elif mode == ARMED or mode == RUNNING:
            if s == M.FAILSAFE:
                self._fail(F_SLAVE_FAILSAFE)
            elif s != M.ARMED and self._want != M.ARMED:
                self._fail(F_SLAVE_RESET if link.reboots else F_SLAVE_FAILSAFE)
        mode = self.mode
        if mode == BOOT:
            # bring the slave to a known state: heard, DISARMED, its decode mode read (it may have been running)
            step = self._boot_step
            if link.mode < 0 or link.age_ms() > _LOST_MS or link.busy() or self._estop > 0:
                pass
            elif step == 0:
                if link.mode == M.ESTOPPED and not self._clearing:
                    self.mode = ESTOP  # latched by someone: only clear() releases it
                    self.fault = F_SLAVE_ESTOP
                else:
                    if link.mode != M.DISARMED:
                        link.request(M.SET_MODE, (M.DISARMED, 1 if self._clearing else 0))
                    self._boot_step = 1
            elif step == 1:
                if link.mode != M.DISARMED and link.req_state != ACKED:
                    self._boot_step = 0  # refused or unanswered: try again
                else:
                    link.config = None
                    link.request(M.GET_CONFIG, (0,))
                    self._boot_step = 2
            elif step == 2:
                if link.req_state != ACKED or link.config is None:
                    self._boot_step = 1
                else:
                    o = self.odometry
                    o.set_counts_per_rev(self.cfg["encoder_lines"] * link.config[0])
                    o.set_limit(self.w_max, 0.02)
                    o.resync()
                    self._clearing = False
                    self.mode = IDLE
        elif self._want >= 0 and not link.busy():
            # the mode change asked for has its answer
            want = self._want
            self._want = -1
            r = link.req_state
            if r == PENDING:
                pass
            elif r != ACKED:
                self._fail(_F_REFUSED if r == REFUSED else _F_NO_ACK)
            elif want == M.ARMED and self.mode == IDLE:
                self.mode = ARMED
        moving = self.mode == RUNNING
        w = self._wheels
        goal = self.goal
        if moving and goal is not None:
            # the drive: (v, w) from the goal, onto the wheel-speed bound
            g = self.geometry
            body = self._body
            g.forward(link.speed[0], link.speed[1], body)  # the measured (v, w), read before step() writes body
            o = self.odometry
            r = goal.step(self.follower, o.x, o.y, o.theta, body[0], body[1], self.dt, body)
            if r == DONE:
                self.goal = None
                self.goals_done += 1
                self.mode = ARMED
                body[0] = 0.0
                body[1] = 0.0
            elif r == STUCK:
                self._fail(F_STUCK)
                body[0] = 0.0
                body[1] = 0.0
            v = body[0]
            om = body[1]
            if v != v or om != om or math.isinf(v) or math.isinf(om):  # never send a non-finite command
                v = om = 0.0
                self._fail(_F_CRASH)
            self.scale = g.wheel_command(v, om, self.w_max, w)
        else:
            w[0] = 0.0
            w[1] = 0.0
        if self._estop > 0:
            self._estop -= 1
            link.send_estop()
        elif not link.flush() and link.mode == M.ARMED and self.mode != IDLE and self.mode != BOOT:
            # zeros in FAULT: the slave may still hear us even if we no longer hear it
            link.send_speed(int(w[0] * 100.0), int(w[1] * 100.0), self.cfg["ttl_ms"])
        if self.ticks % _HEARTBEAT_TICKS == 0:
            link.send_heartbeat(clock.ticks_diff(clock.ticks_ms(), self._t0), self.mode, self.fault, 0)
        if self.host is not None:
            self.host.tick()
