# Safe settings: the bounds in slave.config against the analysis they come from (ddr.stability), and the property
# the slave promises: any SET_GAINS it acknowledges gives a bounded, correctly signed response on the default motor
# (driven through the node and its UART, in virtual time). CPython only, like the other hypothesis tests.
import numpy as np
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from common import messages as M
from ddr import stability
from sim.wired_host import SimHost
from slave import config
from slave.pi import AWC_STATIC, PI
from slave.store import gains_to_e4


def test_every_setting_inside_the_bounds_keeps_every_admissible_motor_damped():
    assert stability.bounds_violations() == []


def test_the_bounds_sit_near_the_edge_of_the_region():
    # 20 % beyond a bound some admissible motor rings (damping below 0.1) or is unstable: the bounds are derived,
    # not arbitrary; at 100 Hz, the slowest rate, with the estimator's default setting
    ki_max, ki_0, ki_per_kp = config.KI_BOUNDS["ma"]
    assert stability.worst_damping(1.2 * config.KP_MAX, 0.0, 100, "ma", 2) < stability.SAFE_ZETA
    assert stability.worst_damping(0.0, 1.2 * ki_0, 100, "ma", 2) < stability.SAFE_ZETA
    assert stability.worst_damping(20.0, 1.2 * (ki_0 + 20 * ki_per_kp), 100, "ma", 2) < stability.SAFE_ZETA
    assert stability.worst_damping(50.0, 1.2 * ki_max, 100, "ma", 2) < stability.SAFE_ZETA
    ki_max, ki_0, ki_per_kp = config.KI_BOUNDS["pll"]
    assert stability.worst_damping(20.0, 1.2 * (ki_0 + 20 * ki_per_kp), 100, "pll", 2, 45.0) < stability.SAFE_ZETA
    assert stability.worst_damping(50.0, 1.2 * ki_max, 100, "pll", 2, 45.0) < stability.SAFE_ZETA


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, config.KP_MAX), st.floats(0.0, 1250.0), st.floats(0.01, 1.0), st.sampled_from([100, 150, 200]),
       st.floats(5.0, 100.0), st.floats(-3000.0, 3000.0))
def test_within_its_bound_the_awc_takes_the_excess_back_monotonically(kp, ki, awc_dt, hz, e, start):
    # saturated, the excess x = v - u obeys x[k+1] = (1 - awc_gain * dt) x[k] + ki * e * dt: with awc_gain * dt
    # <= 1 (slave.config's bound) it settles on ki * e / awc_gain without overshooting it or changing sign
    dt = 1.0 / hz
    awc_gain = awc_dt * config.AWC_DT_MAX * hz
    pi = PI(kp, ki, AWC_STATIC, awc_gain)
    pi.integral = max(-pi.i_max, min(pi.i_max, start + 1023.0 - kp * e))  # an excess `start` of either sign
    goal = ki * e / awc_gain
    gaps = []
    for _ in range(100):
        v = pi.kp * e + pi.integral  # the unsaturated output this update computes
        pi.update(e, 0.0, dt)
        if pi.saturated and v > 0:
            gaps.append(v - 1023.0 - goal)
    for a, b in zip(gaps, gaps[1:]):
        assert abs(b) <= abs(a) + 1e-6 * (1.0 + abs(a)) and a * b >= -1e-9 * (1.0 + a * a)


def acknowledged(h, gains_e4):
    return h.request(M.SET_GAINS, (2,) + gains_e4) == M.OK


# gains across the bounds and beyond them (x 10^-4 as SET_GAINS carries them): about half are refused
gains_e4 = st.tuples(st.integers(0, 700000), st.integers(0, 16000000), st.integers(0, 1300000))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(gains_e4, st.sampled_from([30.0, -30.0, 45.0]))
@example((550000, 12500000, 1000000), 45.0)  # the corners of the bounds, where the damping is least
@example((550000, 12500000, 1000000), -30.0)
@example((550000, 0, 1000000), 30.0)
@example((0, 2800000, 0), 30.0)
@example((100000, 5800000, 0), -30.0)
def test_acknowledged_gains_give_a_bounded_correctly_signed_response(e4, target):
    h = SimHost()
    g = {"kp": e4[0] / 1e4, "ki": e4[1] / 1e4, "awc_gain": e4[2] / 1e4}
    try:
        config.check_gains("gains", g, "ma", 100)
        safe = True
    except ValueError:
        safe = False
    assert acknowledged(h, e4) == safe  # the wire takes exactly what the firmware's check takes
    event("acknowledged" if safe else "refused")
    if not safe:
        assert h.node.gains_e4["l"] == gains_to_e4(config.DEFAULT_GAINS)
        return
    assert h.request(M.SET_MODE, (M.ARMED, 0)) == M.OK
    speeds = []
    crad = int(round(target * 100))

    def command(t):
        h.send(M.SET_SPEED, (crad, crad, 300))
        speeds.append([p.omega for p in h.sim.plants])

    h.run(0.8, every=0.01, each=command)
    w = np.array(speeds) * np.sign(target)  # along the setpoint
    assert np.all(w >= -0.5)  # never backwards
    assert np.all(w <= 50.0 + 1e-9)  # the motor's bound; a runaway loop would sit there
    tail = w[-20:]  # the last 0.2 s
    assert np.ptp(tail) < 0.2 * abs(target) + 2.0  # no sustained oscillation
