# PI controller: the three anti-windup modes under saturation and recovery, limits, bumpless changes, the
# integrator's bound and what a non-finite value does.
from slave.pi import AWC_CLAMP, AWC_NONE, AWC_STATIC, INTEGRAL_LIMIT, PI, awc_from_name

DT = 0.01


def saturate(pi, seconds, error=10.0):
    for _ in range(int(seconds / DT)):
        pi.update(error, 0.0, DT)


def test_proportional_and_integral_action():
    pi = PI(2.0, 10.0, AWC_NONE)
    assert pi.update(1.0, 0.0, DT) == 2.0  # integral is added after the output is formed
    assert abs(pi.integral - 0.1) < 1e-12
    assert abs(pi.update(1.0, 0.0, DT) - 2.1) < 1e-12


def test_output_is_clipped_to_the_limits():
    pi = PI(1000.0, 0.0, AWC_NONE, out_min=-1023.0, out_max=1023.0)
    assert pi.update(5.0, 0.0, DT) == 1023.0
    assert pi.saturated
    assert pi.update(-5.0, 0.0, DT) == -1023.0


def test_no_antiwindup_integrates_up_to_the_integrator_bound():
    pi = PI(50.0, 500.0, AWC_NONE)
    saturate(pi, 0.5)
    assert abs(pi.integral - 2500.0) < 1e-6  # ki * e * t
    saturate(pi, 10.0)
    assert pi.integral == INTEGRAL_LIMIT * 1023.0 == pi.i_max  # never runs away
    saturate(pi, 10.0, -10.0)
    assert pi.integral == -pi.i_max


def test_the_bound_follows_the_duty_limit():
    pi = PI(50.0, 500.0, AWC_NONE, out_min=-400.0, out_max=400.0)
    saturate(pi, 10.0)
    assert pi.integral == INTEGRAL_LIMIT * 400.0


def test_a_non_finite_value_faults_and_outputs_zero_until_reset():
    nan = float("nan")
    inf = float("inf")
    for setpoint, measured in ((nan, 0.0), (5.0, nan), (inf, 0.0), (5.0, -inf), (inf, inf)):
        for awc in (AWC_NONE, AWC_CLAMP, AWC_STATIC):
            pi = PI(40.0, 400.0, awc, 30.0)
            pi.update(5.0, 0.0, DT)
            assert pi.update(setpoint, measured, DT) == 0.0
            assert pi.fault and pi.integral == 0.0 and pi.output == 0.0
            pi.reset()
            assert not pi.fault
            assert pi.update(5.0, 0.0, DT) == 200.0


def test_a_non_finite_integral_faults():
    pi = PI(40.0, 400.0, AWC_STATIC, 30.0)
    pi.integral = float("nan")
    assert pi.update(1.0, 0.0, DT) == 0.0 and pi.fault
    pi = PI(40.0, 400.0, AWC_NONE)
    assert pi.update(1.0, 0.0, float("nan")) == 0.0  # v was finite, the integral it would leave is not
    assert pi.fault and pi.integral == 0.0


def test_static_awc_never_overcorrects_even_on_a_late_tick():
    # awc_gain * dt above 1 would push the integral past the limit, flipping the excess's sign (and above 2 grow it)
    pi = PI(10.0, 0.0, AWC_STATIC, 100.0)
    pi.integral = 3000.0
    pi.update(0.0, 0.0, 0.05)  # a tick 5x late: awc_gain * dt = 5, fed back as 1
    assert pi.integral == 1023.0
    pi.update(0.0, 0.0, 0.05)
    assert pi.integral == 1023.0 and pi.output == 1023.0


def test_clamp_freezes_the_integral_while_pushing_into_saturation():
    pi = PI(50.0, 500.0, AWC_CLAMP)
    saturate(pi, 1.0)
    frozen = pi.integral
    assert frozen < 1023.0
    saturate(pi, 1.0)
    assert pi.integral == frozen
    pi.update(-1.0, 0.0, DT)  # error reversed: integration resumes at once
    assert pi.integral < frozen


def test_static_awc_settles_where_the_feedback_balances_the_error():
    kp, ki, kb, e = 50.0, 500.0, 30.0, 10.0
    pi = PI(kp, ki, AWC_STATIC, kb)
    saturate(pi, 3.0, e)
    # dI/dt = 0 when kb * (v - u) = ki * e, so v = 1023 + ki * e / kb
    v = 1023.0 + ki * e / kb
    assert abs(pi.integral - (v - kp * e)) < 1e-3


def test_recovery_after_windup_is_fastest_with_awc():
    def steps_to_leave_saturation(awc, kb):
        pi = PI(50.0, 500.0, awc, kb)
        saturate(pi, 2.0)
        n = 0
        while pi.update(-1.0, 0.0, DT) >= 1023.0 and n < 100000:
            n += 1
        return n

    none = steps_to_leave_saturation(AWC_NONE, 0.0)
    clamp = steps_to_leave_saturation(AWC_CLAMP, 0.0)
    static = steps_to_leave_saturation(AWC_STATIC, 30.0)
    assert none > 100
    assert clamp <= 1 and static <= 1


def test_zero_awc_gain_is_no_antiwindup():
    a = PI(50.0, 500.0, AWC_STATIC, 0.0)
    b = PI(50.0, 500.0, AWC_NONE)
    for k in range(300):
        e = 10.0 if k < 200 else -3.0
        assert a.update(e, 0.0, DT) == b.update(e, 0.0, DT)


def test_bumpless_enable_starts_from_the_applied_duty():
    pi = PI(40.0, 400.0, AWC_STATIC, 30.0)
    pi.enable(600.0, 2.0)
    assert abs(pi.update(2.0, 0.0, 0.0) - 600.0) < 1e-9


def test_gain_change_does_not_step_the_output():
    pi = PI(40.0, 400.0, AWC_STATIC, 30.0)
    twin = PI(40.0, 400.0, AWC_STATIC, 30.0)
    for _ in range(10):
        pi.update(3.0, 1.0, DT)
        twin.update(3.0, 1.0, DT)
    pi.set_gains(80.0, 400.0, 30.0)
    assert abs(pi.update(3.0, 1.0, 0.0) - twin.update(3.0, 1.0, 0.0)) < 1e-6


def test_reset_clears_the_state():
    pi = PI(40.0, 400.0, AWC_NONE)
    saturate(pi, 0.5)
    pi.reset()
    assert pi.integral == 0.0 and pi.output == 0.0 and not pi.saturated


def test_awc_names():
    assert awc_from_name("none") == AWC_NONE
    assert awc_from_name("clamp") == AWC_CLAMP
    assert awc_from_name("static") == AWC_STATIC
    try:
        awc_from_name("magic")
    except ValueError:
        return
    raise AssertionError("unknown anti-windup accepted")
