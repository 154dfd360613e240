# The default gains as the inner loop of a position loop (BRIEF section 8): unsaturated speed steps overshoot at most
# 5 % on the placeholder motor, measured on the true wheel speed of the simulated slave (ddr.stepresp: the mean
# response over fixed seeds, both directions of rotation), and the saturating step and windup keep their results.
import pytest

from ddr import stepresp
from slave import config


@pytest.fixture(scope="module")
def steps():
    return stepresp.unsaturated_steps()  # the default gains, seeds 0..11: deterministic, about 3 s


def test_every_unsaturated_step_overshoots_at_most_5_percent(steps):
    assert len(steps) == 2 * len(stepresp.STEPS)  # 0 -> 5, 5 -> 10, 10 -> 20, 20 -> 30 rad/s, up and down
    for step, f in steps.items():
        assert f["overshoot_percent"] <= 5.0, (step, f)
        assert f["settling_s"] < 0.5, (step, f)  # and it gets there: within 5 % of the step


def test_the_saturating_step_and_windup_keep_their_results_at_the_defaults():
    sat = stepresp.saturating()
    step = sat["velocity-step static"]
    assert step["overshoot_percent"] < 2.0
    assert step["iae_vs_floor"] <= 1.15
    assert step["iae_vs_none"] <= 0.8  # not the 60 % bar: see the test below and docs/anti-windup.md
    windup = sat["windup static"]
    assert windup["overshoot_percent"] < 5.0 and windup["settling_s"] <= 0.25  # the undershoot after windup
    assert windup["iae"] < sat["windup none"]["iae"]


def test_the_earlier_defaults_overshot_and_wound_up_more_without_awc():
    # the measurement sees what the issue reported: kp 51.9, ki 865 (Ti = 0.6 tau) overshoot about 20 %; there the
    # loop without anti-windup winds up so much that the static AWC's IAE is under 60 % of it (74 % at the defaults,
    # which wind up less: the floor alone is 69 % of theirs; docs/anti-windup.md)
    earlier = {"kp": 51.9, "ki": 865.0, "awc_gain": 30.0}
    assert stepresp.unsaturated_steps(earlier, seeds=2)["5->10"]["overshoot_percent"] > 15.0
    step = stepresp.saturating(earlier)["velocity-step static"]
    assert step["overshoot_percent"] < 2.0 and step["iae_vs_floor"] <= 1.15 and step["iae_vs_none"] <= 0.6
    assert config.DEFAULT_GAINS != earlier
