# Speed estimators: exact on constant speed, converging, robust to variable tick lengths.
import math

from precision import EPS
from slave.speed import MovingAverage, TrackingLoop

CPR = 390


def exact(speed, want):
    """Equal but for rounding: counts x rad per count x 1e6 / us is four roundings, which on the board's 30-bit
    floats land within 2 ulps of the true speed (mean -0.4 ulp over counts 1..400 and ticks 9..100 ms)."""
    return abs(speed - want) < 1e-9 + 4.0 * EPS * abs(want)


def feed(est, rad_s, ticks, dt_us=10000, start=0):
    counts_per_us = rad_s / (2 * math.pi) * CPR / 1e6
    speed = 0.0
    for k in range(1, ticks + 1):
        speed = est.update(start + int(counts_per_us * dt_us * k), dt_us)
    return speed


def test_moving_average_is_exact_on_whole_counts():
    est = MovingAverage(CPR, 5)
    # 39 counts per 10 ms = 0.1 rev per tick = 2*pi*10 rad/s
    for k in range(1, 20):
        speed = est.update(39 * k, 10000)
    assert exact(speed, 2 * math.pi * 10)


def test_moving_average_uses_measured_tick_lengths():
    est = MovingAverage(CPR, 2)
    est.update(0, 10000)
    est.update(39, 10000)
    speed = est.update(39 + 78, 20000)  # a late tick: twice the time, twice the counts
    assert exact(speed, 2 * math.pi * 10)


def test_moving_average_window_one_is_the_m_method():
    est = MovingAverage(CPR, 1)
    est.update(0, 10000)
    assert exact(est.update(3, 10000), 3 * 2 * math.pi / CPR / 0.01)


def test_tracking_loop_converges_without_lag():
    est = TrackingLoop(CPR, 30.0)
    speed = feed(est, 25.0, 300)
    assert abs(speed - 25.0) < 0.5


def test_tracking_loop_stays_exact_far_from_zero_counts():
    est = TrackingLoop(CPR, 30.0)
    speed = feed(est, 25.0, 300, start=(1 << 29))  # the loop only ever sees deltas
    assert abs(speed - 25.0) < 0.5


def test_tracking_loop_reads_zero_when_stopped():
    est = TrackingLoop(CPR, 30.0)
    feed(est, 10.0, 100)
    c = est._last
    for _ in range(300):
        speed = est.update(c, 10000)
    assert speed == 0.0


def test_estimators_refuse_bad_settings():
    for make in (lambda: MovingAverage(CPR, 0), lambda: TrackingLoop(CPR, -1.0), lambda: TrackingLoop(CPR, 0.0)):
        try:
            make()
        except ValueError:
            continue
        raise AssertionError("accepted")
