# Slave configuration: defaults pass their own checks; every bad value is refused with its key named; the safe
# settings (gains and estimator settings inside the bounds derived in docs/anti-windup.md) hold at their edges.
from slave import config

PLL_GAINS = {"kp": 30.0, "ki": 500.0, "awc_gain": 30.0}


def refused(overrides, words=""):
    try:
        config.merged(overrides)
    except ValueError as exc:
        assert words in str(exc), (words, str(exc))
        return True
    return False


def test_defaults_are_valid():
    cfg = config.merged({})
    assert cfg["decode"] == 1 and cfg["loop_hz"] == 100


def test_overrides_are_applied():
    cfg = config.merged({"decode": 4, "estimator": "pll", "gains_l": PLL_GAINS, "gains_r": PLL_GAINS})
    assert cfg["decode"] == 4 and cfg["estimator"] == "pll" and cfg["pll_bandwidth"] == 45.0


def test_bad_values_are_refused():
    bad = (
        {"decode": 3}, {"estimator": "kalman"}, {"loop_hz": 500}, {"pll_bandwidth": 60.0}, {"awc": "magic"},
        {"duty_limit": 2000}, {"pwm_freq": 5000}, {"hint_off_rad_s": 20.0}, {"nonsense": 1},
        {"gains_l": {"kp": 1.0, "ki": -1.0, "awc_gain": 0.0}}, {"gains_r": {"kp": 1.0}},
    )
    for b in bad:
        assert refused(b), b


def gains(kp, ki, awc_gain=30.0):
    return {"gains_l": {"kp": kp, "ki": ki, "awc_gain": awc_gain}}


def test_the_awc_gain_stops_at_one_over_dt():
    assert not refused(gains(50.0, 800.0, 100.0))
    assert refused(gains(50.0, 800.0, 100.01), "gains_l.awc_gain must be at most 100 /s at 100 Hz")
    assert refused(gains(50.0, 800.0, 1e9), "awc_gain")  # the lurch
    # (the bounds scale with the loop rate; only 100 Hz fits the ESP8266's CPU, so that is all a board accepts)
    assert refused(dict(gains(50.0, 800.0, 200.0), loop_hz=200), "loop_hz must be 100")


def test_kp_and_ki_stop_at_the_stable_region_edges():
    kp_max = config.KP_MAX
    ki_max, ki_0, ki_per_kp = config.KI_BOUNDS["ma"]
    assert not refused(gains(kp_max, ki_max))
    assert refused(gains(kp_max + 0.01, 0.0), "gains_l.kp must be at most 55")
    assert not refused(gains(10.0, ki_0 + 10.0 * ki_per_kp))
    assert refused(gains(10.0, ki_0 + 10.0 * ki_per_kp + 0.01), "gains_l.ki must be at most 580")
    assert refused(gains(40.0, ki_max + 0.01), "at most 1250")
    assert not refused(gains(0.0, ki_0))  # integral only: slow but safe
    assert refused(gains(0.0, ki_0 + 0.01))


def test_the_default_gains_are_inside_with_margin():
    g = config.DEFAULT_GAINS
    ki_max, ki_0, ki_per_kp = config.KI_BOUNDS["ma"]
    assert g["kp"] <= 0.95 * config.KP_MAX
    assert g["ki"] <= 0.8 * min(ki_max, ki_0 + ki_per_kp * g["kp"])
    assert g["awc_gain"] <= 0.5 * config.AWC_DT_MAX * 100


def test_the_pll_needs_its_own_lower_gains():
    high = {"kp": 51.9, "ki": 865.0, "awc_gain": 30.0}  # safe with the moving average
    assert not refused({"gains_l": high, "gains_r": high})
    assert refused({"estimator": "pll", "gains_l": high, "gains_r": high},
                   "gains_l.ki must be at most 650 duty per rad with kp 51.9 and the pll")
    assert not refused({"estimator": "pll"})  # the default gains suit both estimators
    pll = {"estimator": "pll", "gains_l": PLL_GAINS, "gains_r": PLL_GAINS}
    assert not refused(pll)
    assert refused(dict(pll, pll_bandwidth=44.9), "pll_bandwidth must be 45 to 50 rad/s at 100 Hz")
    assert refused(dict(pll, loop_hz=200, pll_bandwidth=90.0), "loop_hz must be 100")


def test_the_moving_average_window_is_bounded_by_the_loop_rate():
    assert not refused({"ma_window": 2})
    assert refused({"ma_window": 3}, "ma_window must be at most 2 at 100 Hz")
    assert not refused({"ma_window": 10, "estimator": "pll", "gains_l": PLL_GAINS, "gains_r": PLL_GAINS})  # unused


def test_non_finite_gains_are_refused():
    nan = float("nan")
    inf = float("inf")
    for g in (gains(nan, 1.0), gains(1.0, nan), gains(1.0, 1.0, nan), gains(inf, 1.0), gains(1.0, inf),
              gains(1.0, 1.0, inf)):
        assert refused(g, "gains_l."), g

