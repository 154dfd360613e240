# `ddr sim run`: runs a simulated scenario on the slave firmware and turns its trace into the result JSON.
from ddr import metrics
from ddr.errors import DdrError
from sim import scenarios
from sim.plant import DEFAULT_MOTOR
from sim.slave_sim import SlaveSim, Starved
from slave import config as slave_config


def make_scenario(name, target=None, omega_max=None):
    if name not in scenarios.SCENARIOS:
        raise DdrError("unknown scenario %r: choose one of %s" % (name, ", ".join(sorted(scenarios.SCENARIOS))))
    if name == "velocity-step":
        return scenarios.velocity_step(45.0 if target is None else target)
    return scenarios.windup(omega_max if omega_max is not None else DEFAULT_MOTOR["omega_max_rad_s"])


def run(name, awc="static", target=None, seed=0, config=None, motors=None, irq=None, cpu="central", cpu_factor=1.0):
    """Returns (result dict, trace)."""
    cfg = dict(config or {})
    cfg["awc"] = awc
    motors = motors or {}
    omega_max = min(m.get("omega_max_rad_s", DEFAULT_MOTOR["omega_max_rad_s"]) for m in (
        motors.get("l", DEFAULT_MOTOR), motors.get("r", DEFAULT_MOTOR)))
    scenario = make_scenario(name, target, omega_max)
    try:
        sim = SlaveSim(config=cfg, motors=motors, irq=irq, seed=seed, cpu=cpu, cpu_factor=cpu_factor)
    except ValueError as exc:
        raise DdrError("bad firmware or model setting: %s" % exc) from None
    merged = slave_config.merged(cfg)
    try:
        trace = sim.run(scenario.duration_s, scenario.setpoints)
    except Starved as exc:
        raise DdrError(str(exc)) from None
    t = trace["t_s"]
    per_wheel = {}
    for side in ("l", "r"):
        y = trace["omega_true_" + side]
        m = metrics.step_metrics(t, y, trace["setpoint_" + side], scenario.target, scenario.t_step)
        m["saturated_fraction"] = metrics.saturated_fraction(trace["duty_" + side], sim.loop.wheels[0].pi.out_max)
        late = t >= t[-1] - 0.5
        m["steady_rms_rad_s"] = metrics.rms(y[late] - trace["setpoint_" + side][late])
        per_wheel[side] = m
    lost = sim.counts_lost()
    loop = sim.loop
    result = {
        "scenario": scenario.name,
        "awc": awc,
        "duration_s": round(float(t[-1]), 6),
        "target_rad_s": scenario.target,
        "overshoot_percent": max(w["overshoot_percent"] for w in per_wheel.values()),
        "settling_s": max(w["settling_s"] for w in per_wheel.values()),
        "iae": max(w["iae"] for w in per_wheel.values()),
        "saturated_fraction": max(w["saturated_fraction"] for w in per_wheel.values()),
        "steady_rms_rad_s": max(w["steady_rms_rad_s"] for w in per_wheel.values()),
        "counts_lost": int(sum(lost)),
        "missed_transitions": int(sum(w.decoder.missed for w in loop.wheels)),
        "irq_dropped": sim.irq.dropped,
        "decode_mode": loop.wheels[0].decoder.mode,
        "estimator": merged["estimator"],
        "overruns": loop.overruns,
        "jitter_max_us": loop.jitter_max_us,
        "wheels": per_wheel,
        "seed": seed,
    }
    return result, trace
