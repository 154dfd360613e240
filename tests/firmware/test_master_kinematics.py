# Differential-drive kinematics: forward and inverse undo each other (equal and unequal wheel radii), the wheel bound
# scales (v, w) by one factor so the curvature is kept and no wheel passes w_max, and the top speed.
from master.kinematics import Geometry
from precision import EPS

GEOMETRIES = ((0.035, 0.035, 0.20), (0.035, 0.0357, 0.20), (0.031, 0.029, 0.145), (0.1, 0.05, 1.0))
BODY = ((0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 3.0), (0.0, -3.0), (0.3, 2.0), (-0.7, 1.5), (1.2, -9.0),
        (4.0, 30.0), (-2.0, -45.0))
# forward/inverse are a handful of roundings, more where b - a cancels (|v| >> |w| L): the worst case here is 13 ulps
# in double, 24 on the board's 30-bit floats
REL = 1e-12 + 64.0 * EPS


def close(a, b, tol=REL):
    return abs(a - b) <= tol * (1.0 + abs(a) + abs(b))


def test_forward_undoes_inverse():
    out = [0.0, 0.0]
    back = [0.0, 0.0]
    for r_l, r_r, sep in GEOMETRIES:
        g = Geometry(r_l, r_r, sep)
        for v, w in BODY:
            g.inverse(v, w, out)
            g.forward(out[0], out[1], back)
            assert close(back[0], v) and close(back[1], w), (r_l, r_r, sep, v, w, back)


def test_inverse_undoes_forward():
    out = [0.0, 0.0]
    back = [0.0, 0.0]
    for r_l, r_r, sep in GEOMETRIES:
        g = Geometry(r_l, r_r, sep)
        for w_l, w_r in ((10.0, 10.0), (-5.0, 20.0), (40.0, -40.0), (0.0, 1.0), (-33.3, -0.1)):
            g.forward(w_l, w_r, out)
            g.inverse(out[0], out[1], back)
            assert close(back[0], w_l) and close(back[1], w_r), (r_l, r_r, w_l, w_r, back)


def test_inverse_by_hand():
    g = Geometry(0.05, 0.04, 0.2)
    out = [0.0, 0.0]
    g.inverse(1.0, 2.0, out)  # each wheel's rim speed is v -+ w L / 2 = 0.8 and 1.2 m/s
    assert close(out[0], 0.8 / 0.05) and close(out[1], 1.2 / 0.04)
    g.forward(10.0, 10.0, out)  # the same wheel speed, unequal wheels: a left curve
    assert close(out[0], 0.45) and close(out[1], (0.4 - 0.5) / 0.2)


def test_wheel_command_within_the_bound_is_the_inverse():
    g = Geometry(0.035, 0.0357, 0.2)
    out = [0.0, 0.0]
    inv = [0.0, 0.0]
    for v, w in ((0.5, 1.0), (-0.3, -2.0), (0.0, 0.0), (1.0, 0.0)):
        assert g.wheel_command(v, w, 40.0, out) == 1.0
        g.inverse(v, w, inv)
        assert out == inv


def test_wheel_command_scales_keeping_the_curvature():
    w_max = 40.0
    out = [0.0, 0.0]
    inv = [0.0, 0.0]
    body = [0.0, 0.0]
    scaled = 0
    for r_l, r_r, sep in GEOMETRIES:
        g = Geometry(r_l, r_r, sep)
        for v, w in BODY + ((3.0, 1.0), (-3.0, 1.0), (0.1, 80.0), (5.0, -0.01)):
            k = g.wheel_command(v, w, w_max, out)
            g.inverse(v, w, inv)
            top = max(abs(inv[0]), abs(inv[1]))
            if top <= w_max:
                assert k == 1.0
                continue
            scaled += 1
            assert 0.0 < k < 1.0 and close(k, w_max / top)
            # one factor on both wheels, so on v and w: w / v, the path's curvature, is unchanged
            assert close(out[0], k * inv[0]) and close(out[1], k * inv[1])
            g.forward(out[0], out[1], body)
            assert close(body[0], k * v) and close(body[1], k * w), (v, w, k, body)
            if v != 0.0 and body[0] != 0.0:
                assert close(body[1] / body[0], w / v), (v, w, body)
            # the faster wheel lands exactly on the bound, the other inside it
            assert max(abs(out[0]), abs(out[1])) == w_max, (v, w, out)
    assert scaled >= 20


def test_a_scaled_wheel_never_rounds_above_the_bound():
    # k = w_max / top, then top * k, rounds one ulp above w_max for about 1.5 % of commands (this one gave
    # 40.00000000000001): the faster wheel must be set to the bound, not multiplied onto it
    g = Geometry(0.035, 0.035, 0.2)
    out = [0.0, 0.0]
    g.wheel_command(1.5736804947476521, -39.831515731911146, 40.0, out)
    assert out[0] == 40.0 and -40.0 < out[1] < 0.0, out
    seed = 12345
    for _ in range(3000):  # a fixed pseudo-random sweep (the same under both interpreters)
        seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
        v = (seed % 60001 - 30000) / 10000.0  # -3..3 m/s
        seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
        w = (seed % 80001 - 40000) / 1000.0  # -40..40 rad/s
        g.wheel_command(v, w, 40.0, out)
        assert abs(out[0]) <= 40.0 and abs(out[1]) <= 40.0, (v, w, out)


def test_top_speed_is_both_wheels_at_the_bound_on_the_smaller_wheel():
    out = [0.0, 0.0]
    for r_l, r_r, sep in GEOMETRIES:
        g = Geometry(r_l, r_r, sep)
        v = g.top_speed(40.0)
        assert close(v, min(r_l, r_r) * 40.0)
        assert g.wheel_command(v, 0.0, 40.0, out) == 1.0  # reachable straight ahead without scaling
        assert close(max(abs(out[0]), abs(out[1])), 40.0)
        assert g.wheel_command(2.0 * v, 0.0, 40.0, out) < 1.0


def test_bad_geometry_is_refused():
    for bad in ((0.0, 0.035, 0.2), (0.035, -0.035, 0.2), (0.035, 0.035, 0.0), (1.5, 0.035, 0.2), (0.035, 0.035, 9.0)):
        try:
            Geometry(*bad)
        except ValueError:
            continue
        assert False, bad
