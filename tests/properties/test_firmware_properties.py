# Property-based checks of the firmware's decoder and controller (CPython only: hypothesis does not run on the
# unix port; the exact-sequence tests in tests/firmware run on both).
import sys
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "firmware"))
from rig import decoder  # noqa: E402

from slave.pi import AWC_CLAMP, AWC_NONE, AWC_STATIC, PI  # noqa: E402

ORDER = (0, 2, 3, 1)
walks = st.lists(st.integers(-6, 6), min_size=1, max_size=60)


def reference(mode, moves, start=0):
    """What an ideal decoder of each mode counts for quarter-cycle moves from Gray position `start`."""
    pos = start
    count = 0
    for m in moves:
        for _ in range(abs(m)):
            step = 1 if m > 0 else -1
            b = pos + 1 if step > 0 else pos  # boundary crossed, as the level above it
            pos += step
            if mode == 4:
                count += step
            elif mode == 2 and b % 2 == 1:
                count += step
            elif mode == 1 and ((step > 0 and b % 4 == 1) or (step < 0 and b % 4 == 3)):
                count += step
    return count


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([4, 2, 1]), walks, st.integers(0, 3))
def test_decoder_matches_the_ideal_count_on_any_walk(mode, moves, start):
    dec, drv = decoder(mode, ORDER[start])
    for m in moves:
        drv.steps(m)
    assert dec.count == reference(mode, moves, start)
    assert dec.missed == 0


@settings(max_examples=200, deadline=None)
@given(walks, st.lists(st.integers(0, 3), min_size=1, max_size=20))
def test_x4_jumps_are_counted_as_missed_never_as_motion(moves, jumps):
    dec, drv = decoder(4)
    for m, j in zip(moves, jumps):
        drv.steps(m)
        before, missed = dec.count, dec.missed
        target = ORDER[(ORDER.index(drv.state) + 2) % 4]  # the opposite state: two edges at once
        drv.goto(target)
        assert dec.count - before in (-1, 0, 1)  # the first of the two edges may still be decoded
        assert dec.missed >= missed


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([AWC_NONE, AWC_CLAMP, AWC_STATIC]), st.floats(0.0, 200.0), st.floats(0.0, 3000.0),
       st.floats(0.0, 80.0), st.lists(st.floats(-100.0, 100.0), min_size=1, max_size=100))
def test_pi_output_never_leaves_its_limits(awc, kp, ki, kb, errors):
    pi = PI(kp, ki, awc, kb, -1023.0, 1023.0)
    for e in errors:
        u = pi.update(e, 0.0, 0.01)
        assert -1023.0 <= u <= 1023.0


@settings(max_examples=200, deadline=None)
@given(st.floats(1.0, 200.0), st.floats(10.0, 3000.0), st.floats(1.0, 90.0), st.floats(1.0, 100.0))
def test_static_awc_keeps_the_integrator_bounded_under_sustained_saturation(kp, ki, kb, e):
    pi = PI(kp, ki, AWC_STATIC, kb, -1023.0, 1023.0)
    for _ in range(3000):
        v = pi.kp * e + pi.integral  # the unsaturated output this update computes
        pi.update(e, 0.0, 0.01)
    # equilibrium: kb * (v - u) = ki * e, so v cannot exceed 1023 + ki * e / kb (plus nothing when unsaturated),
    # unless the integrator's own bound keeps it from cancelling a P term beyond that
    top = max(1023.0 + ki * e / kb, kp * e - pi.i_max)
    assert v <= top + 1e-6 * (1.0 + top)
    assert abs(pi.integral) <= pi.i_max


@settings(max_examples=200, deadline=None)
@given(st.floats(1.0, 200.0), st.floats(10.0, 3000.0), st.floats(1.0, 100.0))
def test_clamping_never_integrates_deeper_into_saturation(kp, ki, e):
    pi = PI(kp, ki, AWC_CLAMP, 0.0, -1023.0, 1023.0)
    last = None
    for _ in range(500):
        v = pi.kp * e + pi.integral  # the unsaturated output this update computes
        pi.update(e, 0.0, 0.01)
        if v > 1023.0:
            if last is not None and last > 1023.0:
                assert pi.integral == frozen
            frozen = pi.integral
        last = v
