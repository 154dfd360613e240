# The slave's configuration and gains: defaults, and the checks a configuration must pass before it is used.
#
# Gains are per wheel: kp in duty per rad/s, ki in duty per rad, awc_gain in 1/s (back-calculation, see pi.py).
# The defaults suit the documented placeholder motor (K 0.055 rad/s per duty, tau 0.1 s) until the motors are
# identified, as the inner loop of a position loop: kp = tau / (K * lambda) with lambda = 40 ms (45.5, rounded to
# 45), Ti = kp / ki = 1.2 tau (the PI's zero, 1/Ti, below the motor's pole: unsaturated steps overshoot at most 3 %,
# tests/sim/test_inner_loop.py; Ti = 0.6 tau overshot 33 %), awc_gain 8/s (the best of the saturating step and
# windup recovery at these gains). docs/anti-windup.md has the measurements and what they cost (slower load
# rejection, more lag behind a ramp).

DEFAULT_GAINS = {"kp": 45.0, "ki": 375.0, "awc_gain": 8.0}

# Safe settings: the slave accepts only gains and estimator settings under which its discrete loop stays stable and
# well damped on every motor it admits, whoever sends them. The analysis behind the numbers (the linear loop tick
# by tick: PI, estimator, zero-order-hold motor, the duty applied after the tick's computation) is ddr.stability's
# loop_matrix; docs/anti-windup.md ("Safe settings") has the tables and tests/properties/test_gain_safety.py checks
# every bound against it. Admissible motor: first order, K 0.037..0.083 rad/s per duty and tau 0.067..0.15 s (the
# placeholder's 0.055 and 0.1 within a factor 1.5 either way), any dead-zone (it only lowers the gain); the duty
# goes out 0 to half a tick after the counts are read; any loop rate from 100 to 200 Hz. Criterion: for all of
# those, every closed-loop pole lies inside the unit circle with a damping ratio of at least 0.1 (a ringing mode
# at least halves every cycle). Identified motors outside that range: re-derive (docs/anti-windup.md says how).
AWC_DT_MAX = 1.0  # awc_gain * dt: beyond 1 the back-calculation overshoots the limit (the excess flips sign every
#                   tick), beyond 2 it diverges; at or below 1 the excess decays monotonically
# The moving average: (ma_window - 1) * 100 <= loop_hz (100 Hz of loop rate per tick of averaging, written inline in
# check()): averages of at most 2 ticks at 100 Hz, 3 at 200 Hz
PLL_BW_MIN = 0.45  # pll_bandwidth >= PLL_BW_MIN * loop_hz (and below loop_hz / 2, the tracking loop's own limit)
KP_MAX = 55.0  # duty per rad/s, either estimator
# ki <= min(KI_MAX, KI_AT_KP0 + KI_PER_KP * kp) in duty per rad, per estimator: (KI_MAX, KI_AT_KP0, KI_PER_KP)
KI_BOUNDS = {"ma": (1250.0, 280.0, 30.0), "pll": (650.0, 150.0, 15.0)}

DEFAULTS = {
    "decode": 1,  # 4, 2 or 1 (docs/encoders.md: x1 is the finest mode that loses nothing at top speed)
    "direction_hint": True,
    "hint_on_rad_s": 6.0,
    "hint_off_rad_s": 4.0,
    "estimator": "ma",  # "ma" (the dissertation's moving average) or "pll" (tracking loop); docs/anti-windup.md
    "ma_window": 2,
    "pll_bandwidth": 45.0,  # rad/s; PLL_BW_MIN * loop_hz up to loop_hz / 2
    "loop_hz": 100,
    "awc": "static",
    "duty_limit": 1023,
    "deadzone_comp": 0,  # duty; 0 = off
    "pwm_freq": 1000,  # Hz, shared by every PWM channel on the ESP8266, at most 1 kHz
    "sign_l": 1,
    "sign_r": 1,
    "gains_l": DEFAULT_GAINS,
    "gains_r": DEFAULT_GAINS,
}


def merged(overrides):
    """Defaults updated with `overrides` (a dict), checked; raises ValueError naming the bad key."""
    cfg = {}
    for key in DEFAULTS:
        cfg[key] = DEFAULTS[key]
    if overrides:
        for key in overrides:
            if key not in DEFAULTS:
                raise ValueError("unknown config key " + key)
            cfg[key] = overrides[key]
    check(cfg)
    return cfg


def _refuse(key, rule):
    raise ValueError(key + " must be " + rule)


def check(cfg):
    # Comparisons, not `in` a tuple (a tuple constant would sit in RAM); each refusal names the key and its rule.
    decode = cfg["decode"]
    if decode != 1 and decode != 2 and decode != 4:
        _refuse("decode", "1, 2 or 4")
    est = cfg["estimator"]
    if est != "pll" and est != "ma":
        _refuse("estimator", "pll or ma")
    hz = cfg["loop_hz"]
    if hz != 100:  # 200 Hz would fit the stability analysis, not the ESP8266's CPU (docs/cpu.md)
        _refuse("loop_hz", "100")
    if not 0 < cfg["pll_bandwidth"] * 2.0 / hz < 1.0:
        _refuse("pll_bandwidth", "below loop_hz / 2")
    if not 1 <= cfg["ma_window"] <= 50:
        _refuse("ma_window", "1 to 50")
    if est == "ma" and (cfg["ma_window"] - 1) * 100 > hz:
        raise ValueError("ma_window must be at most %d at %d Hz (a longer average destabilises the loop)"
                         % (1 + hz // 100, hz))
    if est == "pll" and cfg["pll_bandwidth"] < PLL_BW_MIN * hz:
        raise ValueError("pll_bandwidth must be %g to %g rad/s at %d Hz" % (PLL_BW_MIN * hz, 0.5 * hz, hz))
    awc = cfg["awc"]
    if awc != "none" and awc != "clamp" and awc != "static":
        _refuse("awc", "none, clamp or static")
    if not 0 < cfg["duty_limit"] <= 1023:
        _refuse("duty_limit", "1 to 1023")
    if not 0 <= cfg["deadzone_comp"] <= 200:  # a compensation above the motor's dead-zone makes the wheel hunt
        _refuse("deadzone_comp", "0 to 200")
    if not (cfg["sign_l"] == 1 or cfg["sign_l"] == -1) or not (cfg["sign_r"] == 1 or cfg["sign_r"] == -1):
        _refuse("sign_l and sign_r", "1 or -1")  # 0 is no feedback at all: a runaway
    if not (cfg["direction_hint"] is True or cfg["direction_hint"] is False):
        _refuse("direction_hint", "true or false")
    if not 0.0 < cfg["hint_off_rad_s"] < cfg["hint_on_rad_s"] <= 20.0:
        _refuse("hint_on_rad_s and hint_off_rad_s", "0 < off < on <= 20")
    if not 1 <= cfg["pwm_freq"] <= 1000:
        _refuse("pwm_freq", "1 to 1000 Hz")
    if not cfg["hint_off_rad_s"] < cfg["hint_on_rad_s"]:
        _refuse("hint_off_rad_s", "below hint_on_rad_s")
    check_gains("gains_l", cfg["gains_l"], est, hz)
    check_gains("gains_r", cfg["gains_r"], est, hz)


def check_gains(name, g, estimator, loop_hz):
    """Raises ValueError, naming `name`.key, unless g ({"kp", "ki", "awc_gain"}) lies in the safe region for this
    estimator and loop rate (the bounds above). NaN and infinities fail every comparison, so they are refused too."""
    for k in DEFAULT_GAINS:  # kp, ki and awc_gain
        if k not in g or not g[k] >= 0:
            _refuse(name + "." + k, "given and >= 0")
    kp = g["kp"]
    if not kp <= KP_MAX:
        raise ValueError("%s.kp must be at most %g duty per rad/s" % (name, KP_MAX))
    ki_max, ki_0, ki_per_kp = KI_BOUNDS[estimator]
    top = ki_0 + ki_per_kp * kp
    if top > ki_max:
        top = ki_max
    if not g["ki"] <= top:
        raise ValueError("%s.ki must be at most %g duty per rad with kp %g and the %s estimator" % (
            name, top, kp, estimator))
    if not g["awc_gain"] <= AWC_DT_MAX * loop_hz:
        raise ValueError("%s.awc_gain must be at most %g /s at %d Hz (awc_gain * dt <= %g)" % (
            name, AWC_DT_MAX * loop_hz, loop_hz, AWC_DT_MAX))
