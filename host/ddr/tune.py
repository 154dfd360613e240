# `ddr tune`: a motor model to PI, anti-windup and position-loop gains, checked on the nonlinear model.
#
# 1. Second-order theory on K/(tau s + 1): kp = (2 zeta wn tau - 1)/K, ki = wn^2 tau / K (from --zeta/--wn, or from
#    --settling/--overshoot). 2. --optimize: Nelder-Mead over (kp, ki) on the nonlinear model in closed loop (duty
#    saturation, dead-zone, speed bound, x1 count quantisation, the firmware's own PI and moving average), cost =
#    IAE of a saturating and an unsaturated step + a penalty on overshoot beyond 2 %. 3. The AWC gain by a sweep on
#    the saturating step and the windup scenario. 4. Position-loop starting gains from the wheel-speed bound.
# Every design stays inside the slave's safe settings (slave.config.check_gains, docs/anti-windup.md): tune never
# emits gains the firmware would refuse.
import math

import numpy as np
from scipy import optimize

from ddr import hwmodel, metrics, stability
from ddr import models as model_files
from ddr.errors import DdrError
from slave import config as slave_config
from slave.pi import AWC_NONE, AWC_STATIC, PI
from slave.speed import MovingAverage

WHEEL_RADIUS_M = 0.0325
WHEEL_BASE_M = 0.150
LOOP_HZ = 100
CPR = 390  # x1 decoding
WINDOW = 2  # the firmware's moving average


def firmware_refusal(kp, ki, awc_gain):
    """None when the slave takes these gains (as SET_GAINS carries them, x 10^-4) with its default estimator and
    loop rate, else its reason: slave.config's own check, so tune can never emit what the slave would refuse."""
    if not all(math.isfinite(v) for v in (kp, ki, awc_gain)):
        return "the gains must be finite numbers"
    scale = model_files.SCALE
    g = {"kp": round(kp * scale) / scale, "ki": round(ki * scale) / scale, "awc_gain": round(awc_gain * scale) / scale}
    try:
        slave_config.check_gains("gains", g, "ma", LOOP_HZ)
    except ValueError as exc:
        return str(exc)
    return None


def zeta_from_overshoot(percent):
    if not 0 < percent < 100:
        raise DdrError("--overshoot must be between 0 and 100 percent")
    lm = math.log(percent / 100.0)
    return -lm / math.sqrt(math.pi ** 2 + lm * lm)


def pole_placement(K, tau, zeta, wn):
    """PI for K/(tau s + 1) placing the closed-loop poles at s^2 + 2 zeta wn s + wn^2."""
    kp = (2.0 * zeta * wn * tau - 1.0) / K
    if kp <= 0:
        raise DdrError("wn %.3g rad/s is too slow for this motor: pole placement needs wn > %.3g rad/s" % (
            wn, 1.0 / (2.0 * zeta * tau)))
    return kp, wn * wn * tau / K


class LoopSim:
    """The velocity loop on the model, tick by tick, with the firmware's PI and estimator."""

    def __init__(self, model, loop_hz=LOOP_HZ, window=WINDOW, cpr=CPR):
        self.m = model
        self.dt = 1.0 / loop_hz
        self.window = window
        self.cpr = cpr
        b, a = hwmodel.linear_block(model, self.dt)
        # the ZOH blocks are strictly proper (b[0] = 0): y[k] depends on u[k-1], the duty chosen at the last tick
        self.b, self.a = b[1:], a

    def run(self, kp, ki, awc, awc_gain, setpoint, seconds):
        m = self.m
        pi = PI(kp, ki, awc, awc_gain)
        est = MovingAverage(self.cpr, self.window)
        n = int(round(seconds / self.dt))
        b, a = self.b, self.a
        order = len(a) - 1
        uh = [0.0] * (order + 1)  # dead-zoned inputs, newest first
        yh = [0.0] * (order + 1)  # linear-block outputs, newest first
        theta = 0.0
        rad_per_count = 2.0 * math.pi / self.cpr
        w_true = np.zeros(n)
        duty = np.zeros(n)
        dt_us = int(round(self.dt * 1e6))
        wmax = m["omega_max_rad_s"]
        d = m["deadzone_duty"]
        u = 0.0
        w_prev = 0.0
        for k in range(n):
            # plant over one tick under the duty chosen last tick
            ud = u - d if u > d else (u + d if u < -d else 0.0)
            uh = [ud] + uh[:-1]
            y = (sum(b[i] * uh[i] for i in range(len(b))) - sum(a[i] * yh[i - 1] for i in range(1, len(a)))) / a[0]
            yh = [y] + yh[:-1]
            w = wmax if y > wmax else (-wmax if y < -wmax else y)
            theta += 0.5 * (w + w_prev) * self.dt
            w_prev = w
            w_true[k] = w
            speed = est.update(int(math.floor(theta / rad_per_count)), dt_us)
            u = pi.update(setpoint(k * self.dt), speed, self.dt)
            duty[k] = u
        return np.arange(1, n + 1) * self.dt, w_true, duty


def step_metrics(t, w, target):
    """(IAE, overshoot %) of a step from rest, measured as ddr.metrics measures a trace."""
    return metrics.iae(t, w, target), metrics.overshoot_percent(np.r_[0.0, t], np.r_[0.0, w], target)


def top_speed(model):
    """The fastest steady speed the motor reaches: its bound, or full duty's if that is lower."""
    return min(model["omega_max_rad_s"], model["K"] * (1023.0 - model["deadzone_duty"]))


def settles(sim, kp, ki, awc_gain, target):
    """The design holds a step to `target` on the model: the last 0.3 s within 3 % of it, without a limit cycle."""
    t, w, _ = sim.run(kp, ki, AWC_STATIC, awc_gain, lambda s: target, 2.0)
    tail = w[t >= t[-1] - 0.3]
    return bool(np.all(np.isfinite(w)) and np.max(np.abs(tail - target)) <= 0.03 * abs(target))


def design_cost(sim, kp, ki, awc_gain, wmax):
    """IAE of a saturating and an unsaturated step, plus penalties on overshoot beyond 2 % and on not having
    settled within 2 % by the end (a limit cycle must never look cheap)."""
    cost = 0.0
    worst = 0.0
    for frac, weight in ((0.9, 1.0), (0.3, 0.5)):
        target = frac * wmax
        t, w, _ = sim.run(kp, ki, AWC_STATIC, awc_gain, lambda s: target, 1.2)
        iae, over = step_metrics(t, w, target)
        tail = float(np.max(np.abs(w[t >= t[-1] - 0.3] - target))) / target * 100.0
        cost += weight * iae + 10.0 * max(0.0, tail - 2.0) ** 2
        worst = max(worst, over)
    return cost + 10.0 * max(0.0, worst - 2.0) ** 2, worst


def windup_iae(sim, kp, ki, awc, awc_gain, wmax):
    high, low = 1.3 * wmax, 0.5 * wmax
    t, w, _ = sim.run(kp, ki, awc, awc_gain, lambda s: high if s < 1.0 else low, 2.0)
    sp = np.where(t < 1.0, high, low)
    return float(np.abs(sp - w)[t >= 1.0].sum() * (t[1] - t[0]))


def tune_side(model, zeta=0.9, wn=None, settling=None, overshoot=None, do_optimize=False):
    if model["order"] not in (1, 2):
        raise DdrError("model order must be 1 or 2")
    K, tau = model["K"], model["tau_s"]
    if settling is not None or overshoot is not None:
        if settling is None or overshoot is None:
            raise DdrError("give --settling and --overshoot together")
        zeta = zeta_from_overshoot(overshoot)
        wn = 4.0 / (zeta * settling)
    sim = LoopSim(model)
    wmax = top_speed(model)
    method = "pole placement"
    if wn is not None:
        kp, ki = pole_placement(K, tau, zeta, wn)
        why = firmware_refusal(kp, ki, 0.0)
        if why:
            raise DdrError("the design (kp %.4g, ki %.4g) is outside the slave's safe settings: %s; try a lower "
                           "--wn or a longer --settling" % (kp, ki, why))
    else:
        # twice as fast as the open loop, or the fastest of halvings from there that settles on the model; for a
        # lightly damped second-order motor (not the first-order one the formula assumes) an integral-dominant PI
        # with its crossover well below the resonance
        candidates = []
        for k in range(4):
            w = 2.0 / tau / (2 ** k)
            if w * 2.0 * zeta * tau > 1.0:
                candidates.append(("pole placement",) + pole_placement(K, tau, zeta, w) + (w,))
        if model["order"] == 2:
            for div in (2.0, 4.0, 8.0):
                wc = model["wn"] / div
                candidates.append(("integral-dominant", wc / (2.0 * model["wn"] * K), wc / K, wc))
        for method, kp, ki, wn in candidates:
            if firmware_refusal(kp, ki, 0.0) is None and all(
                    settles(sim, kp, ki, 2.0 * ki / kp, f * wmax) for f in (0.9, 0.3)):
                break
        else:
            raise DdrError("no design within the slave's safe settings settles on this model: give --zeta/--wn or "
                           "--settling/--overshoot")
    theory = {"kp": kp, "ki": ki, "method": method}
    awc_gain = 2.0 * ki / kp
    if do_optimize:
        def cost(x):
            if firmware_refusal(math.exp(x[0]), math.exp(x[1]), 0.0):
                return 1e9  # outside the slave's safe settings: never a candidate
            return design_cost(sim, math.exp(x[0]), math.exp(x[1]), awc_gain, wmax)[0]

        sol = optimize.minimize(cost, [math.log(kp), math.log(ki)], method="Nelder-Mead",
                                options={"xatol": 1e-3, "fatol": 1e-4, "maxiter": 200})
        kp, ki = math.exp(sol.x[0]), math.exp(sol.x[1])
    # the AWC gain: sweep, on the saturating step and windup recovery together
    sweep = []
    for g in np.geomspace(2.0, slave_config.AWC_DT_MAX * LOOP_HZ, 15):  # 100 /s at 100 Hz: awc_gain * dt <= 1
        c, over = design_cost(sim, kp, ki, float(g), wmax)
        sweep.append((float(g), c + windup_iae(sim, kp, ki, AWC_STATIC, float(g), wmax), over))
    awc_gain = min(sweep, key=lambda r: r[1])[0]
    why = firmware_refusal(kp, ki, awc_gain)
    if why:
        raise DdrError("the design (kp %.4g, ki %.4g, awc_gain %.4g) is outside the slave's safe settings: %s; "
                       "try a lower --wn" % (kp, ki, awc_gain, why))
    for frac in (0.9, 0.3):
        if not settles(sim, kp, ki, awc_gain, frac * wmax):
            raise DdrError("the design does not settle on this model (step to %.0f %% of top speed): kp %.4g, "
                           "ki %.4g; try another --zeta/--wn or --settling/--overshoot" % (100 * frac, kp, ki))
    t, w, _ = sim.run(kp, ki, AWC_NONE, 0.0, lambda s: 0.9 * wmax, 1.2)
    none_iae, none_over = step_metrics(t, w, 0.9 * wmax)
    t, w, _ = sim.run(kp, ki, AWC_STATIC, awc_gain, lambda s: 0.9 * wmax, 1.2)
    st_iae, st_over = step_metrics(t, w, 0.9 * wmax)
    return {
        "kp": round(kp, 4), "ki": round(ki, 4), "awc_gain": round(awc_gain, 4),
        "design": {"zeta": zeta, "wn": wn, "theory": theory, "optimized": do_optimize,
                   "step_0.9_overshoot_percent": st_over, "step_0.9_iae": st_iae,
                   "no_awc_overshoot_percent": none_over, "no_awc_iae": none_iae,
                   "plant_in_safe_range": stability.plant_in_safe_range(model),
                   "awc_sweep": [(round(g, 3), round(c, 4)) for g, c, _ in sweep]},
    }


def position_gains(models):
    """Starting gains for the master's position loop from the slower wheel's speed bound (the master's issue
    refines them): the polar law's kp_rho, k_alpha, k_beta satisfy k_rho > 0, k_beta < 0, k_alpha > k_rho."""
    from slave import node

    # the motors' bound, or the slave's rated top speed where that is lower (the CPU budget's, docs/cpu.md)
    wmax = min([m["omega_max_rad_s"] for m in models.values()] + [node.RATED_TOP_SPEED_CRAD_S / 100.0])
    v_max = WHEEL_RADIUS_M * wmax
    k_rho = min(3.0, max(0.5, v_max / 0.3))  # saturate at 0.3 m of error
    return {"v_max_m_s": round(v_max, 4), "k_rho": round(k_rho, 3), "k_alpha": round(8.0 / 3.0 * k_rho, 3),
            "k_beta": round(-0.5 * k_rho, 3), "wheel_radius_m": WHEEL_RADIUS_M, "wheel_base_m": WHEEL_BASE_M}


def tune(models, progress=None, **kw):
    """progress(done, total, what) as each wheel's design is done."""
    out = {"version": 1}
    for i, side in enumerate(("l", "r")):
        out[side] = tune_side(models[side], **kw)
        if progress:
            progress(i + 1, 2, "side %s tuned" % side)
        g = out[side]
        g["kp_e4"], g["ki_e4"], g["awc_e4"] = model_files.gains_e4(g)  # what the slave's SET_GAINS carries
    out["position"] = position_gains(models)
    return out
