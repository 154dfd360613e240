# The velocity loop on the simulated slave: unsaturated speed steps, a load step, a ramp, the saturating step.
#
# Measured as BRIEF section 8 asks: the true wheel speed of the simulated slave (its own firmware loop, CPU model and
# encoders) on the placeholder motor. The left wheel runs forward and the right one backward, so both directions of
# rotation are in every figure, and each figure is the worse wheel's. x1 counts make a limit cycle at any constant
# speed (+-0.3 rad/s at 5 rad/s: 5 to 8 % of a 5 rad/s step, whatever the gains), so an unsaturated step is judged on
# the mean response over several seeds (the process noise moves the cycle's phase), which leaves the loop's own
# overshoot; the largest single run and the limit cycle are reported beside it. docs/anti-windup.md has the tables.
#
#   .venv/bin/python -m ddr.stepresp [--kp KP] [--ki KI] [--awc-gain A] [--seeds N] [--json]
import argparse
import json
import math

import numpy as np

from ddr import metrics, simrun
from sim.scenarios import T_STEP_S
from sim.slave_sim import SlaveSim
from slave import config as slave_config

STEPS = ((0.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 30.0))  # rad/s, each also run downwards
SEEDS = 12
HOLD_S = 0.6  # at the first speed before the step (the loop settles in 0.3 s)
AFTER_S = 0.8  # after the step
BAND = 0.05  # settling band, a fraction of the step size
TAIL_S = 0.3  # the end of a run, where the limit cycle is measured
LOAD_SPEED = 20.0  # rad/s, the load step's speed
LOAD_DUTY = 150.0  # the load, in duty at the motor (8 rad/s of droop on the placeholder without control)
RAMP_RATE = 20.0  # rad/s^2, the ramp whose lag is measured (well within the duty limit at 5 to 25 rad/s)


def _config(gains):
    return {"gains_l": gains, "gains_r": gains} if gains else {}


def runs(gains, setpoint, seconds, seeds=SEEDS, load=None, motor=None):
    """(t, speeds): the true speed of each wheel in its direction of travel, speeds[seed][wheel], with the left
    wheel following setpoint(t) and the right one -setpoint(t), on `motor` (default the placeholder)."""
    motors = {"l": motor, "r": motor} if motor else None
    out = []
    for seed in range(seeds):
        sim = SlaveSim(config=_config(gains), motors=motors, seed=seed, load=load)
        tr = sim.run(seconds, lambda t: (setpoint(t), -setpoint(t)))
        out.append((tr["t_s"], tr["omega_true_l"], -tr["omega_true_r"]))
    n = min(len(r[0]) for r in out)
    return out[0][0][:n], np.array([[r[1][:n], r[2][:n]] for r in out])


def step_figures(t, y, start, target, t_step):
    """Overshoot (% of the step), 10-90 % rise time (s), settling into +-BAND of the step (s, inf if never) and IAE
    (rad) after t_step, of a response y that held `start` before it."""
    m = t >= t_step
    tt, yy = t[m], y[m]
    toward = (yy - start) / (target - start)  # 0 before, 1 at the target, in the step's direction
    over = max(0.0, float(toward.max()) - 1.0) * 100.0
    rise = float(tt[np.argmax(toward >= 0.9)] - tt[np.argmax(toward >= 0.1)])
    outside = np.nonzero(np.abs(toward - 1.0) > BAND)[0]
    if not outside.size:
        settle = 0.0
    elif outside[-1] + 1 < tt.size:
        settle = float(tt[outside[-1] + 1] - t_step)
    else:
        settle = math.inf
    return {"overshoot_percent": over, "rise_s": rise, "settling_s": settle,
            "iae": metrics.iae(tt, yy, np.full(tt.shape, target))}


def unsaturated_steps(gains=None, seeds=SEEDS, motor=None):
    """Every step in STEPS, up and down: {"a->b": the mean response's figures (the worse wheel's), with
    single_run_max_percent (the largest overshoot of any one run) and limit_cycle_percent (the largest distance
    from the target over the last TAIL_S of any run, % of the step)}."""
    out = {}
    for lo, hi in STEPS:
        for a, b in ((lo, hi), (hi, lo)):
            t, w = runs(gains, lambda s, a=a, b=b: a if s < HOLD_S else b, HOLD_S + AFTER_S, seeds, motor=motor)
            mean = w.mean(axis=0)
            f = max((step_figures(t, mean[k], a, b, HOLD_S) for k in range(2)),
                    key=lambda x: x["overshoot_percent"])
            single = [step_figures(t, y, a, b, HOLD_S)["overshoot_percent"] for run in w for y in run]
            f["single_run_max_percent"] = max(single)
            tail = w[:, :, t >= t[-1] - TAIL_S]
            f["limit_cycle_percent"] = float(np.abs(tail - b).max()) / abs(b - a) * 100.0
            out["%g->%g" % (a, b)] = f
    return out


def load_step(gains=None, seeds=SEEDS):
    """A load of LOAD_DUTY against the motion at LOAD_SPEED from HOLD_S on: the mean response's largest droop
    (rad/s), the time until it is back within 20 % of that droop for good (s) and its IAE (rad) after the load comes
    on; the worse wheel's."""
    def load(t):
        on = LOAD_DUTY if t >= HOLD_S else 0.0
        return (on, -on)

    t, w = runs(gains, lambda s: LOAD_SPEED, HOLD_S + AFTER_S, seeds, load)
    m = t >= HOLD_S
    worst = None
    for y in w.mean(axis=0):
        err = LOAD_SPEED - y[m]
        droop = float(err.max())
        outside = np.nonzero(np.abs(err) > 0.2 * droop)[0]
        back = float(t[m][outside[-1] + 1] - HOLD_S) if outside[-1] + 1 < err.size else math.inf
        f = {"droop_rad_s": droop, "recovery_s": back, "iae": metrics.iae(t[m], y[m], np.full(err.shape, LOAD_SPEED))}
        worst = f if worst is None or f["iae"] > worst["iae"] else worst
    return worst


def ramp_lag(gains=None, seeds=SEEDS, rate=RAMP_RATE):
    """How far the mean true speed trails a setpoint ramp from 5 to 25 rad/s at `rate` rad/s^2, in seconds (the error
    over the ramp's second half divided by the rate; the worse wheel): the lag a position loop on top sees."""
    t0, t1 = HOLD_S, HOLD_S + 20.0 / rate

    def sp(s):
        return 5.0 if s < t0 else (25.0 if s >= t1 else 5.0 + rate * (s - t0))

    t, w = runs(gains, sp, t1 + 0.2, seeds)
    m = (t >= 0.5 * (t0 + t1)) & (t < t1)
    r = 5.0 + rate * (t[m] - t0)
    return max(float(np.mean(r - y[m])) / rate for y in w.mean(axis=0))


def saturation_floor_iae(target=45.0):
    """The saturating step's lower bound: its IAE with full duty from the step until the wheel reaches the target
    (and exactly the target from then on), on the same simulated slave and ticks as `ddr sim run velocity-step`."""
    tr = SlaveSim().run(1.5, duties=lambda t: (1023, 1023) if t >= T_STEP_S else (0, 0))
    t = tr["t_s"]
    sp = np.where(t >= T_STEP_S, target, 0.0)
    return metrics.iae(t, np.minimum(tr["omega_true_l"], sp), sp)


def saturating(gains=None):
    """`ddr sim run velocity-step` and `windup` (seed 0) at these gains with static AWC and none; the static step
    also gets the saturation floor and its IAE against the floor and against none."""
    out = {}
    for name in ("velocity-step", "windup"):
        for awc in ("static", "none"):
            r, _ = simrun.run(name, awc=awc, config=_config(gains))
            out[name + " " + awc] = {k: r[k] for k in ("overshoot_percent", "settling_s", "iae")}
    step = out["velocity-step static"]
    step["floor_iae"] = saturation_floor_iae()
    step["iae_vs_floor"] = step["iae"] / step["floor_iae"]
    step["iae_vs_none"] = step["iae"] / out["velocity-step none"]["iae"]
    return out


def report(gains=None, seeds=SEEDS):
    return {"gains": dict(gains or slave_config.DEFAULT_GAINS), "seeds": seeds,
            "steps": unsaturated_steps(gains, seeds), "load_step": load_step(gains, seeds),
            "ramp_lag_s": ramp_lag(gains, seeds), "saturating": saturating(gains)}


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _print(rep):
    g = rep["gains"]
    print("kp %g, ki %g, awc_gain %g; mean of %d seeds, worse wheel" % (g["kp"], g["ki"], g["awc_gain"], rep["seeds"]))
    print("| step rad/s | overshoot % | rise 10-90 % s | settling 5 % s | IAE rad | largest single run % "
          "| limit cycle % |")
    print("|---|---|---|---|---|---|---|")
    for name, f in rep["steps"].items():
        print("| %s | %.1f | %.2f | %.2f | %.2f | %.1f | %.1f |" % (
            name.replace("->", " -> "), f["overshoot_percent"], f["rise_s"], f["settling_s"], f["iae"],
            f["single_run_max_percent"], f["limit_cycle_percent"]))
    ld = rep["load_step"]
    print("load of %g duty at %g rad/s: droop %.2f rad/s, back within 20 %% of it after %.2f s, IAE %.3f rad" % (
        LOAD_DUTY, LOAD_SPEED, ld["droop_rad_s"], ld["recovery_s"], ld["iae"]))
    print("lag behind a ramp of %g rad/s^2: %.3f s" % (RAMP_RATE, rep["ramp_lag_s"]))
    for name, f in rep["saturating"].items():
        extra = ""
        if "floor_iae" in f:
            extra = " (floor %.2f: %.3fx; %.0f %% of none)" % (f["floor_iae"], f["iae_vs_floor"],
                                                              100.0 * f["iae_vs_none"])
        print("%s: overshoot %.2f %%, settling %.2f s, IAE %.2f%s" % (name, f["overshoot_percent"], f["settling_s"],
                                                                   f["iae"], extra))


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m ddr.stepresp",
                                description="step responses of the slave's velocity loop in the simulator")
    p.add_argument("--kp", type=float, help="duty per rad/s (default: the firmware's)")
    p.add_argument("--ki", type=float, help="duty per rad")
    p.add_argument("--awc-gain", type=float, help="1/s")
    p.add_argument("--seeds", type=int, default=SEEDS)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    gains = dict(slave_config.DEFAULT_GAINS)
    for k in ("kp", "ki", "awc_gain"):
        if getattr(args, k) is not None:
            gains[k] = getattr(args, k)
    try:
        slave_config.check_gains("gains", gains, "ma", 100)
    except ValueError as exc:
        p.error(str(exc))
    rep = report(gains, args.seeds)
    if args.json:
        print(json.dumps(_finite(rep), indent=1))
    else:
        _print(rep)


if __name__ == "__main__":
    main()
