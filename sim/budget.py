# The slave's CPU budget at speed: the whole slave in the simulator, a master on the other end of the UART sending
# at its rates, both wheels at one speed, on one end of the CPU calibration. What the budget issue measures.
#
# The master is drawn with the firmware's own codec (common.frame, common.messages), not the host's link, so the
# simulator does not depend on the host tools: it arms the slave, then sends SET_SPEED at 50 Hz and HEARTBEAT at
# 5 Hz (MASTER_RATES), as the master firmware will. The right wheel runs 3 % slower so the edge trains of the two
# encoders drift through every phase against each other.
from common import frame
from common import messages as M
from sim.slave_sim import SlaveSim

# the slave's modes by number (ddr.protocol.SLAVE_MODES has them for the host; sim/ does not import the host)
_MODES = ("DISARMED", "ARMED", "BENCH", "FAILSAFE", "ESTOP")

SET_SPEED_HZ = 50
HEARTBEAT_HZ = 5
MASTER_RATES = {"SET_SPEED": SET_SPEED_HZ, "HEARTBEAT": HEARTBEAT_HZ}
SPREAD = 0.995  # right wheel speed / left: the two edge trains drift through every phase within a second
MASTER_PERIOD_US = 20013.0  # the master's own clock: not locked to the slave's ticks, so every phase comes up


class Master:
    """Just enough of a master: frames out on the slave's line, frames in counted by message id."""

    def __init__(self, sim):
        self.sim = sim
        self.tx = M.Encoder()
        self.received = {}
        self.acks = []
        self.parser = frame.Parser(self._on_frame, M.SCHEMAS, M.SIZES)

    def _on_frame(self, msg_id, seq, flags, body, n):
        self.received[msg_id] = self.received.get(msg_id, 0) + 1
        if msg_id == M.ACK:
            self.acks.append(tuple(M.unpack(msg_id, body)))

    def send(self, msg_id, values, ack=False, t_us=None):
        """Now, or at t_us (at or after now: the line keeps its order), on the master's own clock."""
        data = bytes(self.tx.encode(msg_id, values, frame.FLAG_ACK_REQ if ack else 0))
        if t_us is None:
            self.sim.host_write(data)
        else:
            self.sim.down.send(data, t_us)

    def pump(self):
        data = self.sim.host_read()
        if data:
            self.parser.feed(data)


def run(speed_rad_s, duration_s=3.0, cpu="central", cpu_factor=1.0, seed=0, config=None, motors=None,
        settle_s=1.0, exact_passes=False):
    """The slave driven at `speed_rad_s` on both wheels for settle_s + duration_s; figures over the last
    duration_s. Returns a dict (see keys below)."""
    if not 0.0 < speed_rad_s <= 100.0:
        raise ValueError("the budget speed must be above 0 and at most 100 rad/s (what SET_SPEED accepts)")
    if not 0.1 <= duration_s <= 600.0 or not 0.0 <= settle_s <= 60.0:
        raise ValueError("the budget run needs 0.1 to 600 s measured after 0 to 60 s to settle")
    from slave import node as node_mod

    rated = node_mod.RATED_TOP_SPEED_CRAD_S
    if speed_rad_s * 100.0 > rated:  # above the rated top speed: lift the clamp to see what the board would do
        node_mod.RATED_TOP_SPEED_CRAD_S = 10000
    try:
        r = _run(speed_rad_s, duration_s, cpu, cpu_factor, seed, config, motors, settle_s, exact_passes)
    finally:
        node_mod.RATED_TOP_SPEED_CRAD_S = rated
    r["rated_top_speed_rad_s"] = rated / 100.0
    r["above_rated"] = speed_rad_s * 100.0 > rated
    return r


def _run(speed_rad_s, duration_s, cpu, cpu_factor, seed, config, motors, settle_s, exact_passes):
    sim = SlaveSim(link=True, seed=seed, config=config, motors=motors, cpu=cpu, cpu_factor=cpu_factor,
                   exact_passes=exact_passes)
    m = Master(sim)
    m.send(M.SET_MODE, (M.ARMED, 0), ack=True)
    crad_l = int(round(speed_rad_s * 100))
    crad_r = int(round(speed_rad_s * SPREAD * 100))
    every_hb = 1e6 / HEARTBEAT_HZ
    next_speed = next_hb = sim.t_us + 20000.0
    marks = {}

    def mark():
        loop = sim.loop
        marks.update(t=sim.t_us, ticks=loop.ticks, overruns=loop.overruns, received=dict(m.received),
                     dropped=sim.irq.dropped, lost=sim.counts_lost())
        loop.jitter_max_us = 0
        sim.cpu_reset()

    end_settle = sim.t_us + settle_s * 1e6
    end = end_settle + duration_s * 1e6
    settled = False
    while sim.t_us < end:
        t = sim.t_us
        if not settled and t >= end_settle:
            settled = True
            mark()
        # frames go on the line at the master's own instants (up to one tick ahead), in time order
        while next_speed < t + 10000.0 or next_hb < t + 10000.0:
            if next_speed <= next_hb:
                m.send(M.SET_SPEED, (crad_l, crad_r, 300), t_us=max(next_speed, t))
                next_speed += MASTER_PERIOD_US
            else:
                m.send(M.HEARTBEAT, (int(next_hb // 1000) & 0x3FFFFFFF, 0, 0, 0), t_us=max(next_hb, t))
                next_hb += every_hb
        sim.step()
        m.pump()
    loop = sim.loop
    span = (sim.t_us - marks["t"]) * 1e-6
    got = {k: (m.received.get(k, 0) - marks["received"].get(k, 0)) / span for k in (M.TELEMETRY, M.HEARTBEAT)}
    rep = sim.cpu_report()
    lost = sim.counts_lost()
    return {
        "speed_rad_s": speed_rad_s,
        "cpu": cpu,
        "cpu_factor": cpu_factor,
        "mode": loop.wheels[0].decoder.mode,
        "duration_s": round(span, 3),
        "cpu_load_percent": round(rep["load_percent"], 1),
        "cpu_callbacks_percent": round(rep["callbacks_percent"], 1),
        "cpu_main_percent": round(rep["main_percent"], 1),
        "cpu_by_path_percent": {k: round(v, 2) for k, v in rep["by_path_percent"].items()},
        "tick_overruns": loop.overruns - marks["overruns"],
        "tick_jitter_max_us": loop.jitter_max_us,
        "tick_period_us": loop.period_us,
        "ticks_per_s": round((loop.ticks - marks["ticks"]) / span, 1),
        "counts_lost": max(lost),
        "irq_dropped": sim.irq.dropped - marks["dropped"],
        "telemetry_hz": round(got[M.TELEMETRY], 1),
        "heartbeat_hz": round(got[M.HEARTBEAT], 1),
        "slave_mode": _MODES[sim.node.mode],
        "speed_measured_rad_s": round(loop.wheels[0].speed, 2),
        "passes_per_s": round(rep["passes"] / span),
    }
