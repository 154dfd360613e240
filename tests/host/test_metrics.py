# Step metrics against hand-computed values.
import numpy as np
import pytest

from ddr import metrics


def test_overshoot_of_a_step_up_and_a_step_down():
    t = np.arange(6) * 0.1
    assert metrics.overshoot_percent(t, np.array([0, 5, 11, 10.5, 10, 10.0]), 10.0) == pytest.approx(10.0)
    # down from 50 to 25, dipping to 20: 5 beyond on a 25 step
    assert metrics.overshoot_percent(t, np.array([50, 40, 20, 24, 25, 25.0]), 25.0) == pytest.approx(20.0)
    assert metrics.overshoot_percent(t, np.array([0, 5, 8, 9, 9.9, 10.0]), 10.0) == 0.0


def test_settling_time_is_the_last_exit_from_the_band():
    t = np.arange(8) * 0.1
    y = np.array([0, 5, 10.5, 9.7, 10.1, 10.0, 10.0, 10.0])
    assert metrics.settling_s(t, y, 10.0) == pytest.approx(0.4)
    assert metrics.settling_s(t, np.zeros(8), 10.0) == float("inf")


def test_iae_by_the_rectangle_rule():
    t = np.arange(4) * 0.5
    assert metrics.iae(t, np.array([0.0, 1.0, 2.0, 2.0]), 2.0) == pytest.approx(0.5 * (2 + 1))


def test_saturated_fraction():
    assert metrics.saturated_fraction([0, 1023, -1023, 500]) == 0.5
