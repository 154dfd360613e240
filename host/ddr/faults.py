# `ddr sim faults`: a scripted fault campaign against the simulated slave, driven by a simulated master.
#
# The master sends SET_SPEED at 50 Hz and HEARTBEAT at about 17 Hz (every third tick) (re-arming after a failsafe, as a real master would)
# while the host-to-slave line goes through: a clean link, random bit flips at three rates, garbage bursts, byte
# drops, duplicated bytes and frames, delays, disconnects, resets (boot garbage on the line), and an ESTOP.
import math

from common import messages as M
from sim.wired_host import SimHost
from sim.uart import NO_FAULTS

PHASES: tuple = (
    ("clean", 2.0, {}),
    ("flip 1e-3/byte", 3.0, {"flip": 1e-3}),
    ("flip 1e-2/byte", 3.0, {"flip": 1e-2}),
    ("flip 5e-2/byte", 3.0, {"flip": 5e-2}),
    ("garbage bursts", 3.0, {"garbage": 0.2}),
    ("drops 1e-2/byte", 3.0, {"drop": 1e-2}),
    ("duplicates", 3.0, {"dup_write": 0.1, "dup_byte": 0.01}),
    ("delays", 3.0, {"delay": 0.2, "delay_max_us": 20000.0}),
)
DISCONNECTS = 3
RESETS = 3
SPEED_CRAD_S = 2500


class Campaign:
    def __init__(self, seed=0):
        self.h = SimHost(seed=seed)
        self.node = self.h.node
        self.line = self.h.sim.down
        self.sent = {}  # seq -> (msg_id, payload values) of the last frame sent with that seq
        self.log = []  # (t_us, seq, touched) per master frame
        self.accepted = []  # (t_us, seq) accepted by the slave
        self.corrupt_accepted = 0
        self.crashes = 0
        parser = self.node.parser
        inner = parser.on_frame

        def spy(msg_id, seq, flags, body, n):
            want = self.sent.get(seq)
            if want is None or want != (msg_id, M.unpack(msg_id, body)):
                self.corrupt_accepted += 1
            self.accepted.append((self.h.sim.t_us, seq))
            inner(msg_id, seq, flags, body, n)

        parser.on_frame = spy

    def send(self, msg_id, values, ack=False):
        before = self.line.corrupted_writes
        seq = self.h.send(msg_id, values, ack)
        self.sent[seq] = (msg_id, tuple(values))
        self.log.append((self.h.sim.t_us, seq, self.line.corrupted_writes != before))

    def master(self, t_s):
        k = int(round(t_s * 50))
        self.send(M.SET_SPEED, (SPEED_CRAD_S, SPEED_CRAD_S, 300))
        if k % 3 == 0:
            self.send(M.HEARTBEAT, (int(t_s * 1000) & 0x3FFFFFFF, 1, 0, 0))
        tlm = self.h.peer.latest.get(M.TELEMETRY)
        if tlm is not None and tlm.values[9] in (M.FAILSAFE, M.DISARMED) and k % 5 == 0:
            self.send(M.SET_MODE, (M.ARMED, 0), ack=True)

    def run(self, seconds, commanding=True):
        end = self.h.sim.t_us + seconds * 1e6
        next_t = self.h.sim.t_us
        while self.h.sim.t_us < end:
            if commanding and self.h.sim.t_us >= next_t:
                self.master(self.h.sim.t_us * 1e-6)
                next_t += 20000.0
            try:
                self.h.step()
            except Exception:  # a firmware exception is a crash: count it and stop this part of the campaign
                self.crashes += 1
                return

    def frames_lost_after(self, t_event):
        """Intact master frames sent after t_event that were lost before the first one the slave accepted."""
        accepted = {seq for t, seq in self.accepted if t >= t_event}
        lost = 0
        for t, seq, touched in self.log:
            if t < t_event:
                continue
            if seq in accepted:
                break
            if not touched:
                lost += 1
        return lost


def poisson_bound(lam, p=1e-3):
    """Smallest k with P(X > k) < p for X ~ Poisson(lam)."""
    k, term, cdf = 0, math.exp(-lam), math.exp(-lam)
    while 1.0 - cdf >= p:
        k += 1
        term *= lam / k
        cdf += term
    return k


def run(seed=0, progress=None):
    c = Campaign(seed)
    h = c.h
    c.send(M.SET_MODE, (M.ARMED, 0), ack=True)
    steps = len(PHASES) + DISCONNECTS + RESETS + 1
    done = 0
    for _, seconds, faults in PHASES:
        c.line.faults = dict(NO_FAULTS, **faults)
        c.run(seconds)
        done += 1
        if progress:
            progress(done, steps)
    c.line.faults = dict(NO_FAULTS)
    stop_ms, off_ms = [], []
    for _ in range(DISCONNECTS):
        c.run(0.5)  # motion under a clean link, re-armed if needed
        t_cut = h.sim.t_us
        c.line.disconnect()
        t_stale = t_off = None
        end = t_cut + 1.0e6
        while h.sim.t_us < end:
            c.run(0.01)
            wheels = c.node.loop.wheels
            if t_stale is None and wheels[0].setpoint < SPEED_CRAD_S / 100.0:
                t_stale = h.sim.t_us
            if t_off is None and c.node.mode == M.FAILSAFE and all(w.motor.duty == 0 for w in wheels):
                t_off = h.sim.t_us
        # from the last command the slave received (sent just before the cut) to the slave letting go of it
        last_rx = max(t for t, _ in c.accepted if t <= t_cut + 20000)
        stop_ms.append(((t_stale or end) - last_rx) / 1000.0)
        off_ms.append(((t_off or end) - last_rx) / 1000.0)
        c.line.reconnect()
        done += 1
        if progress:
            progress(done, steps)
    resync_lost = []
    for _ in range(RESETS):
        c.run(0.3)
        t_event = h.sim.t_us
        c.line.boot_garbage(t_event)  # the master rebooted: its ROM log and banner reach the slave
        c.run(0.5)
        resync_lost.append(c.frames_lost_after(t_event))
        done += 1
        if progress:
            progress(done, steps)
    # ESTOP in motion; the master keeps commanding speed, unaware
    c.run(0.5)
    c.send(M.ESTOP, (1,))
    nonzero = 0
    end = h.sim.t_us + 1.0e6
    estopped = False
    while h.sim.t_us < end:
        c.run(0.01)
        if c.node.mode == M.ESTOPPED:
            estopped = True
        if estopped and any(w.motor.duty != 0 for w in c.node.loop.wheels):
            nonzero += 1
    done += 1
    if progress:
        progress(done, steps)
    corrupted = c.line.corrupted_writes
    p = c.node.parser
    expected = corrupted * 2.0 ** -16
    return {
        "seed": seed,
        "duration_s": round(h.sim.t_us * 1e-6, 3),
        "frames_sent": len(c.log),
        "frames_corrupted": corrupted,
        "frames_accepted": len(c.accepted),
        "corrupt_accepted": c.corrupt_accepted,
        "corrupt_accept_expected": expected,
        "corrupt_accept_bound": poisson_bound(expected),
        "rejected": {"crc_err": p.crc_err, "cobs_err": p.cobs_err, "overflow": p.overflow, "bad_len": p.bad_len,
                     "bad_version": p.bad_version, "unknown_id": p.unknown_id},
        "seq_gap": c.node.seq_gap,
        "duplicates": c.node.duplicates,
        "uart_overruns": c.line.overruns,
        "resync_frames_lost_max": max(resync_lost),
        "failsafe_stop_ms_max": max(stop_ms),
        "failsafe_motors_off_ms_max": max(off_ms),
        "crashes": c.crashes + c.node.crashes,
        "nonzero_duty_after_estop": nonzero,
        "estopped": estopped,
    }
