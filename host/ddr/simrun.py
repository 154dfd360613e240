# `ddr sim run`: runs a simulated scenario on the slave firmware and turns its trace into the result JSON.
from ddr import metrics
from ddr.errors import DdrError
from sim import scenarios
from sim.plant import DEFAULT_MOTOR
from sim.slave_sim import SlaveSim, Starved
from slave import config as slave_config


def bound_rad_s(motors=None):
    """The slower wheel's speed bound (rad/s): what a target must stay within."""
    motors = motors or {}
    return min(float(motors.get(side, DEFAULT_MOTOR).get("omega_max_rad_s", DEFAULT_MOTOR["omega_max_rad_s"]))
               for side in ("l", "r"))


STEP_TARGET_RAD_S = 45.0  # velocity-step's default target
STEP_TARGET_MIN_RAD_S = 1.0  # below it a step is lost in the speed estimate's noise (0.001 rad/s read 475 % overshoot)


def check_target(name, target, motors=None):
    """A step's target (None: the default, 45 rad/s): velocity-step only, at least 1 rad/s (a smaller step measures
    the noise, not the loop) and within the model's bound (beyond it the wheels never get there)."""
    if name not in scenarios.SCENARIOS:
        raise DdrError("unknown scenario %r: choose one of %s" % (name, ", ".join(all_scenarios())))
    bound = bound_rad_s(motors)
    if name != "velocity-step":
        if target is None:
            return
        raise DdrError("--target is for the velocity-step scenario: windup asks 1.3 x the model's bound (%g rad/s), "
                       "then 0.5 x" % bound)
    if target is None:
        if STEP_TARGET_RAD_S > bound:
            raise DdrError("velocity-step's default target, %g rad/s, is beyond the motors' bound of %g rad/s (the "
                           "model's omega_max_rad_s): give --target within it, e.g. --target %g"
                           % (STEP_TARGET_RAD_S, bound, round(0.9 * bound, 1)))
        return
    if not STEP_TARGET_MIN_RAD_S <= abs(target) <= bound:
        raise DdrError("--target %g rad/s: a step needs %g <= |target| <= %g rad/s (below %g rad/s the speed "
                       "estimate's noise swamps the step; %g is the motors' bound, the model's omega_max_rad_s)"
                       % (target, STEP_TARGET_MIN_RAD_S, bound, STEP_TARGET_MIN_RAD_S, bound))


def all_scenarios():
    """Every scenario sim run takes: the robot's (ddr.robotrun), then the slave's velocity-loop ones."""
    from ddr import robotrun

    return list(robotrun.SCENARIOS) + sorted(scenarios.SCENARIOS)


def make_scenario(name, target=None, omega_max=None):
    if name not in scenarios.SCENARIOS:
        raise DdrError("unknown scenario %r: choose one of %s" % (name, ", ".join(all_scenarios())))
    if name == "velocity-step":
        return scenarios.velocity_step(STEP_TARGET_RAD_S if target is None else target)
    return scenarios.windup(omega_max if omega_max is not None else DEFAULT_MOTOR["omega_max_rad_s"])


def run(name, awc="static", target=None, seed=0, config=None, motors=None, irq=None, cpu="central", cpu_factor=1.0):
    """Returns (result dict, trace)."""
    cfg = dict(config or {})
    cfg["awc"] = awc
    motors = motors or {}
    check_target(name, target, motors)
    scenario = make_scenario(name, target, bound_rad_s(motors))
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
        "overshoot_percent": max(w["overshoot_percent"] for w in per_wheel.values()),  # windup: see undershoot_percent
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
    if scenario.name == "windup":  # its step is down (1.3 x bound to 0.5 x): the peak is an undershoot, named so
        # (overshoot_percent stays beside it for one release, for scripts that read it)
        result["undershoot_percent"] = result["overshoot_percent"]
        for w in per_wheel.values():
            w["undershoot_percent"] = w["overshoot_percent"]
    return result, trace
