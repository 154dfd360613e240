# Hammerstein-Wiener plant: input block, analytic first-order response, output clip, second order, commit.
import math

import numpy as np
import pytest

from sim.plant import DEFAULT_MOTOR, MotorPlant, first_order_step, input_block


def test_input_block_clips_then_removes_the_deadzone():
    assert input_block(50, 82) == 0.0
    assert input_block(-82, 82) == 0.0
    assert input_block(100, 82) == 18.0
    assert input_block(-100, 82) == -18.0
    assert input_block(5000, 82) == 1023 - 82


def test_first_order_matches_the_analytic_step():
    p = MotorPlant(dict(DEFAULT_MOTOR, omega_max_rad_s=327.0))  # the sane top: no clip at these speeds
    t = np.linspace(0.0, 0.5, 51)
    omega, theta = p.sample(500.0, t.tolist())
    expect = np.array([first_order_step(0.055, 0.1, 500.0, x) for x in t])
    assert np.max(np.abs(np.array(omega) - expect)) < 1e-9
    # angle: the exact integral of K u (1 - e^(-t/tau)) while the output block does not clip
    exact = 0.055 * 500 * (0.5 - 0.1 * (1 - math.exp(-5.0)))
    assert theta[-1] == pytest.approx(exact, rel=1e-12)


def test_a_clipped_segment_integrates_the_clipped_speed():
    p = MotorPlant(DEFAULT_MOTOR)
    t = np.linspace(0.0, 1.0, 1001).tolist()
    omega, theta = p.sample(941.0, t)
    assert max(omega) == 50.0
    assert theta[-1] == pytest.approx(np.trapezoid(omega, t), rel=1e-12)


def test_output_block_bounds_the_speed():
    p = MotorPlant(DEFAULT_MOTOR)
    omega, _ = p.sample(941.0, np.linspace(0, 1.0, 11).tolist())
    assert max(omega) == 50.0
    p.commit(1.0)
    assert p.state[0] > 50.0  # the linear block itself goes on: the clip is on its output
    assert p.omega == 50.0


def test_commit_continues_exactly():
    a = MotorPlant(DEFAULT_MOTOR)
    b = MotorPlant(DEFAULT_MOTOR)
    a.sample(600.0, np.linspace(0, 0.2, 21).tolist())
    a.commit(0.1)
    a.sample(600.0, np.linspace(0, 0.1, 11).tolist())
    a.commit(0.1)
    b.sample(600.0, np.linspace(0, 0.2, 21).tolist())
    b.commit(0.2)
    assert a.state[0] == pytest.approx(b.state[0], rel=1e-12)
    assert a.theta == pytest.approx(b.theta, rel=1e-9)


def test_second_order_settles_to_the_same_gain_with_overshoot():
    p = MotorPlant(dict(DEFAULT_MOTOR, order=2, zeta=0.5, wn=30.0, omega_max_rad_s=327.0))
    omega, _ = p.sample(400.0, np.linspace(0, 1.0, 1001).tolist())
    final = 0.055 * 400
    assert omega[-1] == pytest.approx(final, rel=1e-4)
    peak = max(omega) / final - 1
    assert peak == pytest.approx(math.exp(-math.pi * 0.5 / math.sqrt(1 - 0.25)), rel=1e-3)


def test_critically_damped_second_order_works():
    p = MotorPlant(dict(DEFAULT_MOTOR, order=2, zeta=1.0, wn=30.0, omega_max_rad_s=327.0))
    omega, _ = p.sample(400.0, np.linspace(0, 1.0, 101).tolist())
    assert max(omega) <= 0.055 * 400 * 1.001


def test_bad_models_are_refused():
    for bad in ({"order": 3}, {"K": 0.0}, {"tau_s": -1.0}, {"deadzone_duty": -5.0}):
        with pytest.raises(ValueError):
            MotorPlant(dict(DEFAULT_MOTOR, **bad))
