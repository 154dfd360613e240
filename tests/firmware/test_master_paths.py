# Paths and their speed profile: the generated curves' shape (circle length, lemniscate closed, zig-zag corners),
# rounded corners (tangent to both legs, inside the corner), and the profile's curve bound, braking and monotony.
import math

import master_rig as R
from master import paths

F32 = 1e-5  # m: vertices are stored as 32-bit floats


def profiled(n, path, accel=None):
    """The path profiled as the node's planner profiles a stopping leg (its braking budget, m/s^2, or `accel`)."""
    path.profile(n.geometry, n.w_max, n.planner.accel_lin if accel is None else accel, 1e9, 0.0)
    return path


def chord_turns(p):
    return [p.turn(i) for i in range(1, p.n - 1)]


def test_circle_length_is_two_pi_r():
    for radius in (0.15, 0.3, 0.5, 1.0, 5.0, 50.0):
        for laps in (1.0, 2.0):  # (2.5 laps in MAX_POINTS - 1 chords of 0.16 rad would be 0.1 % short)
            p = paths.circle(radius, laps=laps)
            want = 2.0 * math.pi * radius * laps
            assert abs(p.length - want) <= 1e-3 * want, (radius, laps, p.n, p.length / want - 1.0)
            assert p.n <= paths.MAX_POINTS
    # below 0.15 m the 2 cm chords cut the corner by more: the 5 cm circle's 16 chords are 0.64 % short
    p = paths.circle(0.05)
    assert p.n == 17 and abs(p.length / (0.1 * math.pi) - 1.0) < 0.007


def test_circle_starts_at_the_pose_tangent_to_its_heading_and_turns_the_asked_way():
    for radius, th0 in ((0.5, 0.0), (-0.5, 0.0), (0.8, 2.0), (-1.2, -2.5)):
        p = paths.circle(radius, 1.0, -2.0, th0)
        assert abs(p.x[0] - 1.0) < F32 and abs(p.y[0] + 2.0) < F32
        assert abs(p.x[p.n - 1] - 1.0) < F32 and abs(p.y[p.n - 1] + 2.0) < F32  # one lap: back to the start
        half_chord = 0.5 * (2.0 * math.pi / (p.n - 1))  # the first chord leaves at half its turn to the tangent
        assert abs(p.heading(0) - th0 - math.copysign(half_chord, radius)) < 1e-4
        turns = chord_turns(p)
        assert all(t * radius > 0.0 for t in turns)  # left for a positive radius, right for a negative one
        cx = 1.0 - radius * math.sin(th0)  # the centre, |radius| to the side it turns to
        cy = -2.0 + radius * math.cos(th0)
        for i in range(p.n):
            assert abs(math.sqrt((p.x[i] - cx) ** 2 + (p.y[i] - cy) ** 2) - abs(radius)) < F32


def test_lemniscate_is_closed_and_as_long_as_the_curve():
    true_length = 6.0972235  # Gerono's lemniscate, a = 1: the integral of |(cos t, cos 2t)| over one period
    for a, th0 in ((0.5, 0.0), (1.0, 1.0), (3.0, -2.0)):
        p = paths.lemniscate(a, 0.3, -0.2, th0)
        assert p.n <= paths.MAX_POINTS
        assert abs(p.x[0] - 0.3) < F32 and abs(p.y[0] + 0.2) < F32
        assert abs(p.x[p.n - 1] - p.x[0]) < F32 and abs(p.y[p.n - 1] - p.y[0]) < F32  # closed
        assert abs(p.heading(0) - th0) < 0.002  # it leaves the start along the start heading ...
        assert abs(p.heading(p.n - 2) - th0) < 0.002  # ... and comes back along it
        assert abs(p.length - a * true_length) <= 1e-3 * a * true_length
        turns = chord_turns(p)
        assert min(turns) < -0.001 and max(turns) > 0.001  # both lobes: it turns both ways


def test_zigzag_corners():
    for legs, leg_m, corner in ((4, 0.5, 90.0), (5, 0.3, 120.0), (1, 1.0, 90.0), (8, 0.25, 45.0)):
        xs, ys = paths.zigzag_points(legs, leg_m, corner, 1.0, 1.0, 0.3)
        assert len(xs) == legs + 1 == len(ys)
        p = paths.Path(xs, ys, None)
        for i in range(p.n - 1):
            assert abs(p.s[i + 1] - p.s[i] - leg_m) < F32
        assert abs(p.heading(0) - 0.3) < 1e-5
        turns = chord_turns(p)
        assert len(turns) == legs - 1
        for k, t in enumerate(turns):  # alternately left and right by the corner angle
            want = math.radians(corner) * (1.0 if k % 2 == 0 else -1.0)
            assert abs(t - want) < 1e-5, (k, t, want)


def _corner(ax, ay, cx, cy, bx, by, radius):
    """The tangent points and centre of the arc of `radius` that rounds the corner c between legs a->c and c->b."""
    la = math.sqrt((cx - ax) ** 2 + (cy - ay) ** 2)
    lb = math.sqrt((bx - cx) ** 2 + (by - cy) ** 2)
    ux, uy = (cx - ax) / la, (cy - ay) / la
    vx, vy = (bx - cx) / lb, (by - cy) / lb
    turn = math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)
    t = radius * math.tan(abs(turn) / 2.0)
    if t > 0.45 * min(la, lb):
        t = 0.45 * min(la, lb)
        radius = t / math.tan(abs(turn) / 2.0)
    side = 1.0 if turn > 0 else -1.0
    sx, sy = cx - ux * t, cy - uy * t
    return (sx, sy), (cx + vx * t, cy + vy * t), (sx - side * uy * radius, sy + side * ux * radius), radius


def _inside(px, py, a, b, c, eps=F32):
    """Point p inside (or on) the triangle a, b, c."""
    def cross(o, q):
        return (q[0] - o[0]) * (py - o[1]) - (q[1] - o[1]) * (px - o[0])
    d1, d2, d3 = cross(a, b), cross(b, c), cross(c, a)
    return (d1 >= -eps and d2 >= -eps and d3 >= -eps) or (d1 <= eps and d2 <= eps and d3 <= eps)


def test_rounded_corners_are_tangent_arcs_inside_the_corner():
    cases = (
        ([0.0, 0.5, 0.5], [0.0, 0.0, 0.5], 0.1),  # 90 degrees left
        ([0.0, 0.5, 1.0], [0.0, 0.0, -0.3], 0.2),  # a shallow right
        ([0.0, 0.1, 0.1], [0.0, 0.0, 0.1], 0.5),  # legs too short for the radius: the arc shrinks to fit 45 % of them
        paths.zigzag_points(4, 0.5, 120.0) + (0.1,),
        paths.zigzag_points(3, 0.4, 90.0, 0.2, 0.1, 1.0) + (0.05,),
    )
    for xs, ys, radius in cases:
        p = paths.rounded(xs, ys, radius)
        assert abs(p.x[0] - xs[0]) < F32 and abs(p.y[p.n - 1] - ys[-1]) < F32
        px = list(p.x)
        py = list(p.y)
        for i in range(1, len(xs) - 1):
            start, end, centre, r = _corner(xs[i - 1], ys[i - 1], xs[i], ys[i], xs[i + 1], ys[i + 1], radius)
            # the arc begins and ends on the legs, at the tangent points
            j0 = min(range(p.n), key=lambda j: (px[j] - start[0]) ** 2 + (py[j] - start[1]) ** 2)
            j1 = min(range(p.n), key=lambda j: (px[j] - end[0]) ** 2 + (py[j] - end[1]) ** 2)
            assert abs(px[j0] - start[0]) < F32 and abs(py[j0] - start[1]) < F32, (i, start, px[j0], py[j0])
            assert abs(px[j1] - end[0]) < F32 and abs(py[j1] - end[1]) < F32, (i, end, px[j1], py[j1])
            assert j1 - j0 >= 2
            for j in range(j0, j1 + 1):
                # on the circle whose centre is r from both legs (so tangent to both) ...
                assert abs(math.sqrt((px[j] - centre[0]) ** 2 + (py[j] - centre[1]) ** 2) - r) < F32
                # ... and inside the corner: the triangle of the two tangent points and the corner
                assert _inside(px[j], py[j], start, (xs[i], ys[i]), end), (i, j, px[j], py[j])
        # no corner left: the heading changes by at most one chord's turn of the smallest arc at any vertex
        r_min = min(_corner(xs[i - 1], ys[i - 1], xs[i], ys[i], xs[i + 1], ys[i + 1], radius)[3]
                    for i in range(1, len(xs) - 1))
        assert max(abs(t) for t in chord_turns(p)) <= paths.STEP_M / r_min + 1e-4


def test_rounded_leaves_a_straight_polyline_alone():
    p = paths.rounded([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], 0.2)
    assert p.n == 2 and abs(p.length - 2.0) < F32


def test_the_profile_holds_the_curve_bound_on_a_circle():
    n = R.node()
    g = n.geometry
    w_max = n.w_max
    wheels = [0.0, 0.0]
    for radius in (0.3, 0.5, 2.0):
        p = profiled(n, paths.circle(radius), 175.0)  # braking over millimetres: the curve bound is what limits
        bound = g.top_speed(w_max) / (1.0 + g.sep / (2.0 * radius))  # v*(s) = r w_max / (1 + |k| L / 2)
        checked = 0
        for i in range(1, p.n - 1):
            if p.length - p.s[i] < 0.05:
                continue  # braking for the end
            assert abs(p.v[i] - bound) <= 1e-3 * bound, (radius, i, p.v[i], bound)
            # at that speed on that curve the outer wheel runs exactly at the bound
            k = abs(p.turn(i)) / (0.5 * (p.s[i + 1] - p.s[i - 1]))
            g.inverse(p.v[i], p.v[i] * k, wheels)
            assert abs(max(abs(wheels[0]), abs(wheels[1])) - w_max) <= 1e-4 * w_max
            checked += 1
        assert checked > p.n // 2


def test_the_profile_brakes_to_zero_at_the_end_within_the_acceleration():
    n = R.node()
    a = n.planner.accel_lin
    for p in (paths.circle(0.5), paths.Path([0.0, 0.3, 0.6, 2.0], [0.0, 0.1, 0.0, 0.0], None),
              paths.rounded(*(paths.zigzag_points(4, 0.5, 90.0) + (0.1,)))):
        profiled(n, p)
        last = p.n - 1
        assert p.v[last] == 0.0
        assert p.speed_at(last - 1, p.s[last]) == 0.0
        for i in range(p.n):
            assert p.v[i] <= p.limit(i) + 1e-6
            assert p.v[i] * p.v[i] <= 2.0 * a * (p.length - p.s[i]) + 1e-4  # can always stop by the end
            if i:
                ds = p.s[i] - p.s[i - 1]
                assert abs(p.v[i] ** 2 - p.v[i - 1] ** 2) <= 2.0 * a * ds + 1e-4


def _sweep(p, step=0.002):
    """speed_at from the start to the end every `step` m, each on its own segment: [(s, speed)]."""
    out = []
    i = 0
    k = 0
    end = p.s[p.n - 1]
    while k * step < end:
        s = k * step
        while i < p.n - 2 and p.s[i + 1] < s:
            i += 1
        out.append((s, p.speed_at(i, s)))
        k += 1
    out.append((end, p.speed_at(p.n - 2, end)))
    return out


def test_speed_at_on_a_straight_stop_is_monotone():
    n = R.node()
    a = n.planner.accel_lin
    top = n.geometry.top_speed(n.w_max)
    xs = [0.2 * k for k in range(11)]  # 2 m in ten collinear segments
    p = profiled(n, paths.Path(xs, [0.0] * 11, None))
    sweep = _sweep(p)
    assert abs(sweep[0][1] - top) < 1e-5 and sweep[-1][1] == 0.0  # entered at the top speed (no v_start limit)
    for k in range(1, len(sweep)):
        s, v = sweep[k]
        assert v <= sweep[k - 1][1] + 1e-6, (k, s, v, sweep[k - 1])  # never faster further on
        assert v * v <= 2.0 * a * (p.length - s) + 1e-4
    # from rest (v_start 0), the same path rises then falls: one peak
    p.profile(n.geometry, n.w_max, a, 0.0, 0.0)
    speeds = [v for _, v in _sweep(p)]
    peak = speeds.index(max(speeds))
    assert 0 < peak < len(speeds) - 1 and speeds[0] == 0.0
    for k in range(1, len(speeds)):
        if k <= peak:
            assert speeds[k] >= speeds[k - 1] - 1e-6, k
        else:
            assert speeds[k] <= speeds[k - 1] + 1e-6, k


def test_waypoint_speeds_cap_the_profile():
    p = profiled(R.node(), paths.Path([0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0], [0.3, 0.5, 0.2, 0.4]))
    assert [round(p.limit(i), 4) for i in range(p.n)] == [0.3, 0.5, 0.2, 0.4]
    for i in range(p.n):
        assert p.v[i] <= p.limit(i) + 1e-6
    assert p.v[3] == 0.0


def test_bad_paths_are_refused():
    for xs, ys in (([0.0], [0.0]), ([0.0, 1.0], [0.0]), ([0.0, 0.0], [1.0, 1.0]),
                   ([0.001 * k for k in range(paths.MAX_POINTS + 1)], [0.0] * (paths.MAX_POINTS + 1))):
        try:
            paths.Path(xs, ys, None)
        except ValueError:
            continue
        assert False, (xs, ys)
    for make in (lambda: paths.circle(0.01), lambda: paths.lemniscate(50.0), lambda: paths.zigzag_points(0)):
        try:
            make()
        except ValueError:
            continue
        assert False


def test_a_path_of_max_points_vertices():
    n = paths.MAX_POINTS
    p = paths.Path([0.01 * k for k in range(n)], [0.0] * n, None)
    assert p.n == n and abs(p.length - 0.01 * (n - 1)) < F32
