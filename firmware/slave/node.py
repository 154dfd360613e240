# The slave on the wire: commands in, telemetry out, modes, and the watchdog that stops the wheels on its own.
#
# Modes: DISARMED (motors off) -> SET_MODE ARMED -> wheel speeds from SET_SPEED; BENCH: open-loop duty from
# SET_DUTY; FAILSAFE: no valid frame for 500 ms, motors off until an acknowledged SET_MODE; ESTOP: latched by an
# ESTOP frame, cleared only by SET_MODE(DISARMED, clear_estop=1). A SET_SPEED older than min(ttl, 300 ms) ramps the
# wheels to zero and is never resumed: only a new command moves them again (docs/protocol.md).
import struct

try:
    from micropython import const
except ImportError:  # CPython: const is the identity
    def const(x):  # type: ignore[misc]
        return x

from common import frame
from common import messages as M
from slave import config as config_mod
from slave.pi import awc_from_name
from slave.store import gains_from_e4, gains_to_e4

_CMD_TIMEOUT_MS = const(300)
_LINK_TIMEOUT_MS = const(500)
# Everything periodic is counted in control ticks (100 Hz by default), so that the link's work is phased against
# the tick instead of landing on it: every frame the slave sends on its own goes out in the tick's pass (TELEMETRY
# on even ticks, HEARTBEAT, LINK_STATS or ERROR on odd ones); what is received is handled in the passes between
# ticks, and only while the next tick is more than LINK_GUARD_US away (docs/cpu.md has the board's costs).
_TELEMETRY_TICKS = const(2)  # 50 Hz at 100 Hz
_HEARTBEAT_TICKS = const(20)  # 5 Hz: TELEMETRY (mode, status) at 50 Hz already says the slave is alive
_STATS_TICKS = const(100)  # 1 Hz
_ERROR_TICKS = const(50)  # ERROR frames at most 2 Hz
LINK_GUARD_US = 2500  # no link work when the next tick is closer: a longer link pass makes the tick late by the rest
_RX_BYTES_PER_PASS = const(16)  # bytes read per pass (one SET_SPEED or HEARTBEAT frame)
# ERROR codes
_ERR_STORE = const(1)  # a setting applied but could not be saved
_ERR_DEFAULTS = const(2)  # the settings file was missing or bad: running on defaults
_ERR_FAILSAFE = const(3)  # link lost: motors off
_ERR_MISSED_EDGES = const(4)  # the decoders counted impossible transitions (detail: how many more since the last report)
_ERR_CRASH = const(5)  # the main loop caught an exception: motors off
_ERR_NONFINITE = const(6)  # a wheel's PI went non-finite (detail: 1 left, 2 right): that wheel coasts, FAILSAFE
DECEL_RAD_S2 = 200.0  # the stale-command ramp to zero
_SPEED_LIMIT_CRAD_S = const(10000)  # |SET_SPEED| above 100 rad/s is refused as a bad argument
# The rated top speed: the fastest both wheels can turn with the CPU budget held at the pessimistic end of the
# calibration (0 overruns, jitter < 20 %, no count lost, >= 15 % CPU left: docs/cpu.md). Commands beyond it are
# clamped to it, not refused: a position loop that asks for more gets the most the slave can count.
RATED_TOP_SPEED_CRAD_S = 4000
_TELEMETRY_FMT = M.FORMATS[M.TELEMETRY]
_HEARTBEAT_FMT = M.FORMATS[M.HEARTBEAT]
_ACK_FMT = M.FORMATS[M.ACK]
_ERROR_FMT = M.FORMATS[M.ERROR]
_LINK_STATS_FMT = M.FORMATS[M.LINK_STATS]


class SlaveNode:
    """`build(overrides)` returns a new velocity loop (slave.app.build bound to the hardware)."""

    reraise = False  # tests set it: poll() then re-raises instead of turning an exception into FAILSAFE

    def __init__(self, uart, clock, build, store):
        self.uart = uart
        self.clock = clock
        self._build = build
        self.store = store
        self.flags = 0
        settings, ok = store.load()
        if not ok:
            self.flags |= M.FLAG_CONFIG_DEFAULTS
            settings = None
        self.overrides = {}
        self.gains_e4 = {}
        self._apply_settings(settings)
        self.loop = self._make_loop()
        self.mode = M.DISARMED
        self._one = bytearray(1)
        self._readinto = uart.readinto
        # the board's UART counts no overruns (0xFFFF on the wire: not measured); asked once, as a failed attribute
        # lookup allocates its exception
        self._counts_overruns = hasattr(uart, "overruns")
        self.parser = frame.Parser(self._on_frame, M.SCHEMAS, M.UART_SIZES)
        self.tx = M.Encoder()  # replies, telemetry and heartbeats share one sequence space
        now = clock.ticks_ms()
        self._t0 = now
        self._last_frame = now
        self._cmd_deadline = now
        self._cmd_live = False
        self._duty_l = 0
        self._duty_r = 0
        self._sp = [0.0, 0.0]  # rad/s: the last command, ramped towards zero once it is stale
        self._last_tick = now
        self._peer_seq = -1
        self._peer_id = -1
        self._speed_seq = -1  # seq of the last command applied; -1: none since the last mode change
        self._last_result = None
        self.stale_dropped = 0
        self.crashes = 0
        self.seq_gap = 0
        self.duplicates = 0
        self.last_err = _ERR_DEFAULTS if self.flags & M.FLAG_CONFIG_DEFAULTS else 0  # HEARTBEAT says it from boot
        self.errors = 0
        self._err_pending = _ERR_DEFAULTS if self.flags & M.FLAG_CONFIG_DEFAULTS else 0
        self._err_detail = 0
        self._err_wait = 0  # ticks until another ERROR frame may go
        self._missed_seen = 0
        self._motors_off()

    # settings -------------------------------------------------------------------------------------------------

    def _apply_settings(self, settings):
        cfg = dict(settings["config"]) if settings else {}
        for side in ("l", "r"):
            if settings:
                e4 = list(settings["gains_e4"][side])
            else:
                e4 = gains_to_e4(config_mod.DEFAULTS["gains_" + side])
            self.gains_e4[side] = e4
            cfg["gains_" + side] = gains_from_e4(e4)
        try:
            config_mod.merged(cfg)
        except (ValueError, TypeError, KeyError):  # a valid checksum over values of the wrong kind
            self.flags |= M.FLAG_CONFIG_DEFAULTS
            cfg = {"gains_l": config_mod.DEFAULTS["gains_l"], "gains_r": config_mod.DEFAULTS["gains_r"]}
            for side in ("l", "r"):
                self.gains_e4[side] = gains_to_e4(cfg["gains_" + side])
        self.overrides = cfg

    def _make_loop(self):
        return self._build(self.overrides)

    def _persist(self):
        cfg = {}
        for k in self.overrides:
            if not k.startswith("gains_"):
                cfg[k] = self.overrides[k]
        try:
            self.store.save(cfg, self.gains_e4)
        except OSError:
            self._error(_ERR_STORE, 0)  # the setting applies now but did not persist
            return
        self.flags &= ~M.FLAG_CONFIG_DEFAULTS  # a valid file exists now

    def _error(self, code, detail):
        """Report through HEARTBEAT.last_err at once and an ERROR frame (rate-limited) from poll()."""
        self.last_err = code
        self.errors += 1
        self._err_pending = code
        self._err_detail = detail

    # motors ---------------------------------------------------------------------------------------------------

    def _motors_off(self):
        for wheel in self.loop.wheels:
            wheel.enabled = False
            wheel.pi.reset()
            wheel.setpoint = 0.0
            wheel.motor.coast()
        sp = self._sp
        sp[0] = 0.0  # in place: FAILSAFE can come while driving, and allocating then means a GC pause
        sp[1] = 0.0
        self._cmd_live = False

    def _enter(self, mode):
        self.mode = mode
        self._motors_off()
        self._speed_seq = -1  # a new sender (a rebooted master) starts its sequence anywhere
        if mode == M.ARMED:
            for wheel in self.loop.wheels:
                wheel.enabled = True

    # the wire -------------------------------------------------------------------------------------------------

    def _send(self, msg_id, values, flags):
        self.tx.send(self.uart, msg_id, values, flags)

    def _ack(self, msg_id, seq, result):
        tx = self.tx
        struct.pack_into(_ACK_FMT, tx.payload, 0, msg_id, seq, result)  # no tuple, no *args: this goes out armed
        tx.send(self.uart, M.ACK, None, 0)

    def _on_frame(self, msg_id, seq, flags, body, n):
        now = self.clock.ticks_ms()
        duplicate = seq == self._peer_seq and msg_id == self._peer_id
        if self._peer_seq >= 0 and not duplicate:
            self.seq_gap += (seq - self._peer_seq - 1) & 0xFF
        self._peer_seq = seq
        self._peer_id = msg_id
        if duplicate:
            self.duplicates += 1
            if flags & frame.FLAG_ACK_REQ and self._last_result is not None:
                self._ack(msg_id, seq, self._last_result)  # re-acknowledged as before, not re-applied
            return
        self._last_frame = now  # only a new valid frame keeps the link alive
        if msg_id == M.SET_SPEED or msg_id == M.SET_DUTY:
            # a command older than the last one applied (reordered or replayed) is dropped, never applied
            if self._speed_seq >= 0 and not 0 < ((seq - self._speed_seq) & 0xFF) < 128:
                self.stale_dropped += 1
                self._last_result = None
                return
        if msg_id == M.SET_MODE and not flags & frame.FLAG_ACK_REQ:
            self._last_result = None  # a mode change must be acknowledged: refused unheard
            return
        if msg_id == M.SET_SPEED or msg_id == M.SET_DUTY or msg_id == M.HEARTBEAT:
            result = self._command(msg_id, body, now)  # the 50 Hz traffic: decoded without allocating
        else:
            result = self._handle(msg_id, M.unpack(msg_id, body), now)
        if result == M.OK and (msg_id == M.SET_SPEED or msg_id == M.SET_DUTY):
            self._speed_seq = seq
        self._last_result = result
        if flags & frame.FLAG_ACK_REQ and result is not None:
            self._ack(msg_id, seq, result)

    def _handle(self, msg_id, v, now):
        mode = self.mode
        if msg_id == M.ESTOP:
            self._enter(M.ESTOPPED)
            return M.OK
        if msg_id == M.SET_MODE:
            return self._set_mode(v[0], v[1])
        if msg_id == M.SET_GAINS:
            return self._set_gains(v)
        if (msg_id == M.GET_GAINS or msg_id == M.GET_CONFIG) and (mode == M.ARMED or mode == M.BENCH):
            return M.BAD_STATE  # a reply costs the board ~2-4 ms: more than a pass may take while the wheels turn
        if msg_id == M.GET_GAINS:
            side = v[0]
            if side > 1:
                return M.BAD_ARG
            e4 = self.gains_e4["lr"[side]]
            self._send(M.GAINS, (side, e4[0], e4[1], e4[2]), 0)
            return None
        if msg_id == M.SET_CONFIG:
            return self._set_config(v)
        if msg_id == M.GET_CONFIG:
            self._send(M.CONFIG, self._config_values(), 0)
            return None
        return M.UNSUPPORTED

    def _command(self, msg_id, body, now):
        """HEARTBEAT, SET_SPEED and SET_DUTY, read straight from the frame's body (payload at offset 4)."""
        if msg_id == M.HEARTBEAT:
            return M.OK
        left = M.i16(body, 4)
        right = M.i16(body, 6)
        ttl = M.u16(body, 8)
        if not ttl:
            return M.BAD_ARG  # good for no time at all: it would only start a ramp from a speed never meant to hold
        if msg_id == M.SET_SPEED:
            if self.mode != M.ARMED:
                return M.BAD_STATE
            if not (-_SPEED_LIMIT_CRAD_S <= left <= _SPEED_LIMIT_CRAD_S and -_SPEED_LIMIT_CRAD_S <= right <= _SPEED_LIMIT_CRAD_S):
                return M.BAD_ARG
            top = RATED_TOP_SPEED_CRAD_S
            sp = self._sp
            sp[0] = (top if left > top else (-top if left < -top else left)) * 0.01
            sp[1] = (top if right > top else (-top if right < -top else right)) * 0.01
        else:
            if self.mode != M.BENCH:
                return M.BAD_STATE
            if not (-1023 <= left <= 1023 and -1023 <= right <= 1023):
                return M.BAD_ARG
            self._duty_l = left
            self._duty_r = right
        self._cmd_deadline = self.clock.ticks_add(now, ttl if ttl < _CMD_TIMEOUT_MS else _CMD_TIMEOUT_MS)
        self._cmd_live = True
        return M.OK

    def _set_mode(self, mode, clear):
        if self.mode == M.ESTOPPED:
            if mode == M.DISARMED and clear == 1:
                self._enter(M.DISARMED)
                return M.OK
            return M.BAD_STATE
        if mode not in (M.DISARMED, M.ARMED, M.BENCH):
            return M.BAD_ARG
        self._enter(mode)
        return M.OK

    def _set_gains(self, v):
        if self.mode != M.DISARMED:
            return M.BAD_STATE
        side, kp, ki, awc = v
        if side > 2 or not all(0 <= g <= 0x3FFFFFFF for g in (kp, ki, awc)):
            return M.BAD_ARG
        ov = self.overrides  # the gains must be safe with the estimator and loop rate they will run with
        try:
            config_mod.check_gains("gains", gains_from_e4((kp, ki, awc)),
                                   ov.get("estimator", config_mod.DEFAULTS["estimator"]),
                                   ov.get("loop_hz", config_mod.DEFAULTS["loop_hz"]))
        except ValueError:
            return M.BAD_ARG
        for s in ((0, 1) if side == 2 else (side,)):
            name = "lr"[s]
            self.gains_e4[name] = [kp, ki, awc]
            g = gains_from_e4(self.gains_e4[name])
            self.overrides["gains_" + name] = g
            self.loop.wheels[s].pi.set_gains(g["kp"], g["ki"], g["awc_gain"])
        self._persist()
        return M.OK

    def _config_values(self):
        c = config_mod.merged(self.overrides)
        return (c["decode"], 1 if c["estimator"] == "pll" else 0, c["ma_window"], c["loop_hz"], awc_from_name(c["awc"]),
                int(round(c["pll_bandwidth"] * 10)), c["duty_limit"], c["deadzone_comp"])

    def _set_config(self, v):
        if self.mode != M.DISARMED:
            return M.BAD_STATE
        decode, est, window, hz, awc, bw, limit, dz = v
        if est > 1 or awc > 2:
            return M.BAD_ARG
        cfg = dict(self.overrides)
        cfg.update({"decode": decode, "estimator": "pll" if est else "ma", "ma_window": window, "loop_hz": hz,
                    "awc": "static" if awc == 2 else ("clamp" if awc else "none"), "pll_bandwidth": bw / 10.0,
                    "duty_limit": limit, "deadzone_comp": dz})
        try:
            config_mod.merged(cfg)
        except ValueError:
            return M.BAD_ARG
        self.overrides = cfg
        self.loop = self._make_loop()  # new decoders re-register their pin IRQs
        self._motors_off()
        self._persist()
        return M.OK

    # the main-loop step ---------------------------------------------------------------------------------------

    def poll(self):
        """One pass of the slave's main loop. Never raises: an exception anywhere stops the motors (FAILSAFE) and
        is counted, so a bug cannot leave a wheel driven by a dead loop."""
        try:
            return self._poll()
        except Exception:
            if self.reraise:
                raise
            self.crashes += 1
            for wheel in self.loop.wheels:
                wheel.enabled = False
                wheel.motor.coast()
            self.mode = M.FAILSAFE
            self.last_err = _ERR_CRASH
            return True

    def _poll(self):
        clock = self.clock
        loop = self.loop
        wait = clock.ticks_diff(loop.next_due(), clock.ticks_us())
        if wait <= 0:
            self._tick_pass()
            return True
        if wait >= LINK_GUARD_US:  # received frames, only while they cannot delay the next tick
            self.parser.pump(self._readinto, self._one, _RX_BYTES_PER_PASS, False)
        return False

    def _tick_pass(self):
        """The control tick, with the watchdog just before it, then at most one frame out: TELEMETRY on even
        ticks; HEARTBEAT, LINK_STATS or a pending ERROR on odd ones (so no pass carries two)."""
        now = self.clock.ticks_ms()
        self._watchdog(now, self.clock.ticks_diff(now, self._last_tick) * 0.001)
        self._last_tick = now
        loop = self.loop
        loop.poll()
        w = loop.wheels
        if (w[0].pi.fault or w[1].pi.fault) and self.mode != M.FAILSAFE:
            self._enter(M.FAILSAFE)
            self._error(_ERR_NONFINITE, 1 if w[0].pi.fault else 2)
        k = loop.ticks
        if self._err_wait > 0:
            self._err_wait -= 1
        if not k % _TELEMETRY_TICKS:
            self._telemetry(now)
        elif k % _HEARTBEAT_TICKS == 1:
            self._heartbeat()
        elif k % _STATS_TICKS == 3:
            self._link_stats()
        elif self._err_pending and self._err_wait <= 0:
            self._err_wait = _ERROR_TICKS
            tx = self.tx
            struct.pack_into(_ERROR_FMT, tx.payload, 0, self._err_pending, self._err_detail & 0xFFFF,
                             self.errors & 0xFFFF)
            tx.send(self.uart, M.ERROR, None, 0)
            self._err_pending = 0

    def _heartbeat(self):
        clock = self.clock
        tx = self.tx
        struct.pack_into(_HEARTBEAT_FMT, tx.payload, 0, clock.ticks_diff(clock.ticks_ms(), self._t0) & 0x3FFFFFFF,
                         self.mode, self.status(), self.last_err)
        tx.send(self.uart, M.HEARTBEAT, None, 0)

    def _link_stats(self):
        missed = self.loop.wheels[0].decoder.missed + self.loop.wheels[1].decoder.missed
        if missed > self._missed_seen:
            self._error(_ERR_MISSED_EDGES, missed - self._missed_seen)
            self._missed_seen = missed
        p = self.parser
        tx = self.tx
        struct.pack_into(_LINK_STATS_FMT, tx.payload, 0, p.frames & 0xFFFF, p.crc_err & 0xFFFF, p.cobs_err & 0xFFFF,
                         p.overflow & 0xFFFF, (p.bad_len + p.bad_version) & 0xFFFF, p.unknown_id & 0xFFFF,
                         self.seq_gap & 0xFFFF, self.uart.overruns & 0xFFFF if self._counts_overruns else 0xFFFF)  # 0xFFFF: not measured (the board)
        tx.send(self.uart, M.LINK_STATS, None, 0)

    def _watchdog(self, now, dt):
        mode = self.mode
        if mode != M.ARMED and mode != M.BENCH:  # (`mode in (...)` would build a tuple on every pass)
            return
        if self.clock.ticks_diff(now, self._last_frame) >= _LINK_TIMEOUT_MS:
            self._enter(M.FAILSAFE)
            self._error(_ERR_FAILSAFE, _LINK_TIMEOUT_MS)
            return
        stale = self.clock.ticks_diff(now, self._cmd_deadline) >= 0
        if mode == M.BENCH:
            live = self._cmd_live and not stale
            w = self.loop.wheels
            w[0].motor.set_duty(self._duty_l if live else 0)
            w[1].motor.set_duty(self._duty_r if live else 0)
            return
        if stale:
            self._cmd_live = False
            step = DECEL_RAD_S2 * dt
            for i in range(2):
                s = self._sp[i]
                self._sp[i] = 0.0 if -step <= s <= step else (s - step if s > 0 else s + step)
        w = self.loop.wheels
        w[0].setpoint = self._sp[0]
        w[1].setpoint = self._sp[1]

    def status(self):
        s = self.flags
        if self.mode == M.ARMED and not self._cmd_live:
            s |= M.FLAG_STALE_COMMAND
        if self.mode == M.FAILSAFE:
            s |= M.FLAG_LINK_LOST
        for w in self.loop.wheels:
            if w.pi.saturated:
                s |= M.FLAG_SATURATED
            if w.decoder.missed:
                s |= M.FLAG_MISSED_EDGES
        return s

    def _telemetry(self, now):
        # inline, not through helpers: every Python call costs the board about 25 us, and this runs at 50 Hz
        w = self.loop.wheels
        wl = w[0]
        wr = w[1]
        s = self.flags
        mode = self.mode
        if mode == M.ARMED and not self._cmd_live:
            s |= M.FLAG_STALE_COMMAND
        elif mode == M.FAILSAFE:
            s |= M.FLAG_LINK_LOST
        if wl.pi.saturated or wr.pi.saturated:
            s |= M.FLAG_SATURATED
        if wl.decoder.missed or wr.decoder.missed:
            s |= M.FLAG_MISSED_EDGES
        # speeds in 0.01 rad/s, saturated to i16 (inline: a helper call would cost the board ~25 us, four times)
        a = int(wl.setpoint * 100.0)
        b = int(wr.setpoint * 100.0)
        c = int(wl.speed * 100.0)
        d = int(wr.speed * 100.0)
        tx = self.tx
        struct.pack_into(_TELEMETRY_FMT, tx.payload, 0, self.clock.ticks_diff(now, self._t0) & 0x3FFFFFFF,
                         a if -32768 <= a <= 32767 else (32767 if a > 0 else -32768),
                         b if -32768 <= b <= 32767 else (32767 if b > 0 else -32768),
                         c if -32768 <= c <= 32767 else (32767 if c > 0 else -32768),
                         d if -32768 <= d <= 32767 else (32767 if d > 0 else -32768),
                         wl.sign * wl.decoder.count, wr.sign * wr.decoder.count, wl.motor.duty, wr.motor.duty,
                         mode, s)
        tx.send(self.uart, M.TELEMETRY, None, 0)


