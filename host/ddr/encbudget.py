# `ddr sim encoders`: counts lost per decode mode and wheel speed under the IRQ-service model (docs/encoders.md).
#
# Both wheels run open loop at the duty that gives each speed (the right 3 % slower, so the two edge trains drift
# through every phase) on a motor fast enough for 60 rad/s, from rest: the run includes the acceleration through
# every lower speed. The firmware decodes as it would on the board (the direction hint follows its counts);
# count error = |ideal - decoded| at the end, callbacks still queued left out. An edge the decoder counts the wrong
# way (x1 without the hint reads the direction late) is off by 2, one missed and one subtracted, so the error can
# reach twice ideal_counts: it is an error, not a number of edges lost (counts_lost, its old name, stays one release).
from sim.slave_sim import SlaveSim, Starved

FAST_MOTOR = {"order": 1, "K": 0.08, "tau_s": 0.1, "deadzone_duty": 82.0, "omega_max_rad_s": 75.0}
SPEEDS = (10, 20, 30, 40, 45, 50, 55, 60)


def measure(mode, speed, duration_s=2.0, seed=0, irq=None, hint=True, cpu="pessimistic"):
    """One row; at the pessimistic end of the CPU calibration by default: a mode the board may not serve is out."""
    sim = SlaveSim(config={"decode": mode, "direction_hint": hint}, motors={"l": FAST_MOTOR, "r": FAST_MOTOR},
                   irq=irq, seed=seed, cpu=cpu)
    m = FAST_MOTOR
    sim.hold_duties(speed / m["K"] + m["deadzone_duty"], 0.97 * speed / m["K"] + m["deadzone_duty"])
    starved = False
    covered_s = duration_s
    try:
        sim.run(duration_s, lambda t: (0.0, 0.0))
    except Starved:  # the callbacks took the whole CPU: the board would be livelocked, counting what it can
        starved = True
        # the simulator stops at the stall, having fed the edges of the next 0.5 to 1 s (STARVED_US) whatever the
        # duration: the counts cover up to the last edge fed, which the row says
        offered = sim._edges[:sim._edge_i]
        covered_s = round((offered[-1][0] if offered else sim._chunk[0]) * 1e-6, 3)
    lost = sim.counts_lost()
    return {
        "mode": mode,
        "speed_rad_s": speed,
        "starved": starved,
        "covered_s": covered_s,  # simulated seconds the counts are over: the duration, or less or more when starved
        "count_error": int(sum(lost)),
        "counts_lost": int(sum(lost)),  # the old name of count_error (it was never edges lost: see above)
        "ideal_counts": int(sum(abs(c) for c in sim.ideal_counts)),
        "irq_dropped": sim.irq.dropped,
        "missed_transitions": int(sum(w.decoder.missed for w in sim.loop.wheels)),
        "queue_max": sim.irq.queue_max,
        "callbacks_cpu_percent": None if starved else round(sim.cpu_report()["callbacks_percent"], 1),
    }


def table(modes=(4, 2, 1), speeds=SPEEDS, duration_s=2.0, irq=None, hint=True, progress=None):
    rows = []
    for mode in modes:
        for speed in speeds:
            rows.append(measure(mode, speed, duration_s, irq=irq, hint=hint))
            if progress:
                progress(len(rows), len(modes) * len(speeds))
    return rows


def budget_holds(mode, rated_rad_s, cpu="pessimistic", duration_s=1.0):
    """Whether the whole slave, link at its rates, holds the CPU budget in `mode` at the rated speed."""
    from sim import budget
    from sim.slave_sim import Starved

    try:
        r = budget.run(rated_rad_s, duration_s=duration_s, settle_s=0.5, cpu=cpu, config={"decode": mode})
    except Starved:
        return False
    return (r["tick_overruns"] == 0 and r["tick_jitter_max_us"] < 0.2 * r["tick_period_us"] and not r["counts_lost"]
            and r["cpu_load_percent"] <= 85.0)


def default_mode(rows, rated_rad_s, margin=1.1, cpu="pessimistic"):
    """The finest mode that loses no count at every measured speed up to margin * rated, and in which the whole
    slave holds its CPU budget at the rated speed."""
    for mode in (4, 2, 1):
        mine = [r for r in rows if r["mode"] == mode and r["speed_rad_s"] <= rated_rad_s * margin]
        if mine and all(r["count_error"] == 0 and not r.get("starved") for r in mine) \
                and budget_holds(mode, rated_rad_s, cpu):
            return mode
    return None
