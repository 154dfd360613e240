# Slave configuration: defaults pass their own checks; every bad value is refused with its key named.
from slave import config


def test_defaults_are_valid():
    cfg = config.merged()
    assert cfg["decode"] == 1 and cfg["loop_hz"] == 100


def test_overrides_are_applied():
    cfg = config.merged({"decode": 4, "estimator": "pll"})
    assert cfg["decode"] == 4 and cfg["estimator"] == "pll"


def test_bad_values_are_refused():
    bad = (
        {"decode": 3}, {"estimator": "kalman"}, {"loop_hz": 500}, {"pll_bandwidth": 60.0}, {"awc": "magic"},
        {"duty_limit": 2000}, {"pwm_freq": 5000}, {"hint_off_rad_s": 20.0}, {"nonsense": 1},
        {"gains_l": {"kp": 1.0, "ki": -1.0, "awc_gain": 0.0}}, {"gains_r": {"kp": 1.0}},
    )
    for b in bad:
        try:
            config.merged(b)
        except ValueError:
            continue
        raise AssertionError("accepted %r" % (b,))
