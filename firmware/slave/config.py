# The slave's configuration and gains: defaults, and the checks a configuration must pass before it is used.
#
# Gains are per wheel: kp in duty per rad/s, ki in duty per rad, awc_gain in 1/s (back-calculation, see pi.py).
# The defaults suit the documented placeholder motor (K 0.055 rad/s per duty, tau 0.1 s) until the motors are
# identified: kp = tau / (K * lambda) with lambda = 35 ms, Ti = 0.6 tau, awc_gain 30/s. docs/anti-windup.md has the
# sweep behind them (the AWC gain trades step overshoot against windup-recovery undershoot).

DEFAULT_GAINS = {"kp": 51.9, "ki": 865.0, "awc_gain": 30.0}

DEFAULTS = {
    "decode": 1,  # 4, 2 or 1 (docs/encoders.md: x1 is the finest mode that loses nothing at top speed)
    "direction_hint": True,
    "hint_on_rad_s": 6.0,
    "hint_off_rad_s": 4.0,
    "estimator": "ma",  # "ma" (the dissertation's moving average) or "pll" (tracking loop); docs/anti-windup.md
    "ma_window": 2,
    "pll_bandwidth": 30.0,  # rad/s; must stay below loop_hz / 2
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


def merged(overrides=None):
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


def check(cfg):
    if cfg["decode"] not in (1, 2, 4):
        raise ValueError("decode must be 1, 2 or 4")
    if cfg["estimator"] not in ("pll", "ma"):
        raise ValueError("estimator must be pll or ma")
    if not 100 <= cfg["loop_hz"] <= 200:
        raise ValueError("loop_hz must be 100 to 200")
    if not 0 < cfg["pll_bandwidth"] * 2.0 / cfg["loop_hz"] < 1.0:
        raise ValueError("pll_bandwidth must be below loop_hz / 2")
    if not 1 <= cfg["ma_window"] <= 50:
        raise ValueError("ma_window must be 1 to 50")
    if cfg["awc"] not in ("none", "clamp", "static"):
        raise ValueError("awc must be none, clamp or static")
    if not 0 < cfg["duty_limit"] <= 1023:
        raise ValueError("duty_limit must be 1 to 1023")
    if not 0 <= cfg["deadzone_comp"] < 1023:
        raise ValueError("deadzone_comp must be 0 to 1022")
    if not 1 <= cfg["pwm_freq"] <= 1000:
        raise ValueError("pwm_freq must be 1 to 1000 Hz")
    if not cfg["hint_off_rad_s"] < cfg["hint_on_rad_s"]:
        raise ValueError("hint_off_rad_s must be below hint_on_rad_s")
    for side in ("gains_l", "gains_r"):
        g = cfg[side]
        for k in ("kp", "ki", "awc_gain"):
            if k not in g or g[k] < 0:
                raise ValueError(side + "." + k + " must be given and >= 0")
