# Simulated encoder: the IRQ edges it reports agree with a brute-force walk over the levels, in every mode.
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.encoder import GRAY, Encoder

RISE, FALL, BOTH = 1, 2, 3
MODES = {"x4": {0: BOTH, 1: BOTH}, "x2": {0: BOTH}, "x1": {0: RISE}}


def brute(step, theta_samples, triggers, level):
    """Walk every level change between dense samples; keep the edges whose pin and edge raise an IRQ."""
    out = []
    for th in theta_samples[1:]:
        target = math.floor(th / step)
        while level != target:
            new = level + (1 if target > level else -1)
            old_s, new_s = int(GRAY[level % 4]), int(GRAY[new % 4])
            for ch, shift in ((0, 1), (1, 0)):
                was, now = (old_s >> shift) & 1, (new_s >> shift) & 1
                if was != now and triggers.get(ch, 0) & (RISE if now else FALL):
                    out.append((ch, 1 if new > level else -1))
            level = new
    return out, level


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(MODES)),
       # moves of at least 1e-9 rad (or none): a wheel's angle between two plant samples, not denormal dust whose
       # edge times the linear interpolation cannot order
       st.lists(st.floats(-0.2, 0.2).map(lambda x: x if abs(x) >= 1e-9 else 0.0), min_size=2, max_size=30),
       st.floats(-10.0, 10.0))
def test_irq_edges_match_a_brute_force_walk(mode, moves, theta0):
    enc = Encoder(theta0=theta0)
    enc.set_triggers(MODES[mode])
    theta = (theta0 + np.concatenate([[0.0], np.cumsum(moves)])).tolist()
    t = [1000.0 * k for k in range(len(theta))]
    times, bounds, back, level = enc.irq_edges(t, theta)
    expect, end_level = brute(enc.step, theta, MODES[mode], int(math.floor(theta0 / enc.step)))
    assert level == end_level
    got = [(int(1 - (b & 1)), -1 if k else 1) for b, k in zip(bounds, back)]
    assert got == expect
    assert all(b >= a for a, b in zip(times, times[1:]))


def test_edge_times_at_constant_speed_are_exact():
    enc = Encoder()
    enc.set_triggers(MODES["x4"])
    omega = 10.0  # rad/s
    t = np.linspace(0.0, 10000.0, 9)
    times, _, _, _ = enc.irq_edges(t.tolist(), (omega * t * 1e-6).tolist())
    expect = np.arange(1, len(times) + 1) * enc.step / omega * 1e6
    assert np.max(np.abs(np.array(times) - expect)) < 1e-6


def test_channel_states_between_samples():
    enc = Encoder()
    step = enc.step
    t = [0.0, 100.0, 200.0]
    theta = [0.0, 4.0 * step, 8.0 * step]  # one level every 25 us
    got = enc.states_at(t, theta, [10.0, 30.0, 60.0, 80.0, 110.0, 190.0])
    assert got == [GRAY[0], GRAY[1], GRAY[2], GRAY[3], GRAY[0], GRAY[3]]
