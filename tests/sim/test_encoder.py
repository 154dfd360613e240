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
        target = int(math.floor(th / step))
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
@given(st.sampled_from(sorted(MODES)), st.lists(st.floats(-0.2, 0.2), min_size=2, max_size=30),
       st.floats(-10.0, 10.0))
def test_irq_edges_match_a_brute_force_walk(mode, moves, theta0):
    enc = Encoder(theta0=theta0)
    enc.set_triggers(MODES[mode])
    theta = theta0 + np.concatenate([[0.0], np.cumsum(moves)])
    t = np.arange(theta.size) * 1000.0
    times, bounds, back = enc.irq_edges(t, theta)
    expect, end_level = brute(enc.step, theta, MODES[mode], int(math.floor(theta0 / enc.step)))
    assert enc.level == end_level
    got = [(int(1 - (b & 1)), -1 if k else 1) for b, k in zip(bounds, back)]
    assert got == expect
    assert np.all(np.diff(times) >= 0)


def test_edge_times_at_constant_speed_are_exact():
    enc = Encoder()
    enc.set_triggers(MODES["x4"])
    omega = 10.0  # rad/s
    t = np.linspace(0.0, 10000.0, 9)
    times, _, _ = enc.irq_edges(t, omega * t * 1e-6)
    expect = np.arange(1, times.size + 1) * enc.step / omega * 1e6
    assert np.max(np.abs(times - expect)) < 1e-6
