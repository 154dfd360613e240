# Odometry against exact arcs: constant wheel speeds drive arcs whose pose is known in closed form; integer count
# totals in, as the slave's telemetry delivers them. Exact where every frame carries the same whole counts, within
# a count where the counts are the floor of a continuous wheel angle, over 10^5 frames too; backwards; the jump guard.
import math

from master.kinematics import Geometry
from master.odometry import Odometry, wrap
from precision import EPS

# m, rad: where the closed form and the odometry integrate the same exact arcs, 1e-9 in double; the board's 30-bit
# floats round each frame's step and the closed form (these runs' worst is 6.3 ulps, 3 um): 16 ulps, 7.6 um
TOL = 1e-9 + 16.0 * EPS


def feed(o, d_l, d_r, frames, c_l=0, c_r=0):
    """`frames` frames of (d_l, d_r) counts each after totals (c_l, c_r); returns the last totals."""
    for _ in range(frames):
        c_l += d_l
        c_r += d_r
        o.update(c_l, c_r)
    return c_l, c_r


def arc(g, cpr, s_l_counts, s_r_counts, x0=0.0, y0=0.0, th0=0.0):
    """Closed-form pose after the wheels rolled these counts at a constant ratio: one arc (or a line)."""
    s_l = 2.0 * math.pi * g.r_l * s_l_counts / cpr
    s_r = 2.0 * math.pi * g.r_r * s_r_counts / cpr
    ds = 0.5 * (s_l + s_r)
    dth = (s_r - s_l) / g.sep
    if dth == 0.0:
        return x0 + ds * math.cos(th0), y0 + ds * math.sin(th0), th0
    r = ds / dth
    return (x0 + r * (math.sin(th0 + dth) - math.sin(th0)), y0 - r * (math.cos(th0 + dth) - math.cos(th0)),
            th0 + dth)


def near(o, pose, tol=TOL):
    return abs(o.x - pose[0]) <= tol and abs(o.y - pose[1]) <= tol and abs(o.theta - pose[2]) <= tol


def started(g, cpr, c_l=0, c_r=0):
    o = Odometry(g, cpr)
    o.update(c_l, c_r)  # the first frame is the reference: no motion
    assert o.x == 0.0 and o.y == 0.0 and o.theta == 0.0 and o.updates == 0
    return o


def test_a_straight_line_is_exact():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 390, 123456, -77)  # the slave's totals need not start at zero
    feed(o, 13, 13, 250, 123456, -77)
    assert near(o, arc(g, 390, 3250, 3250)) and o.updates == 250
    assert abs(o.x - 2.0 * math.pi * 0.035 * 3250 / 390) <= TOL and o.y == 0.0


def test_a_straight_line_from_a_set_pose():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 1560)
    o.set_pose(1.0, -2.0, 0.7)
    feed(o, 40, 40, 100)
    assert near(o, arc(g, 1560, 4000, 4000, 1.0, -2.0, 0.7))


def test_constant_wheel_speeds_drive_the_closed_form_arc():
    for r_l, r_r, sep, cpr, d_l, d_r in ((0.035, 0.035, 0.2, 390, 10, 14), (0.035, 0.035, 0.2, 780, 30, 7),
                                         (0.035, 0.0357, 0.2, 390, 12, 12), (0.03, 0.04, 0.15, 1560, -20, 35),
                                         (0.035, 0.035, 0.2, 390, 9, -9)):
        g = Geometry(r_l, r_r, sep)
        o = started(g, cpr)
        for frames in (1, 7, 50, 200):  # the closed form at every checkpoint along the same run
            done = o.updates
            feed(o, d_l, d_r, frames - done if frames > done else 0, d_l * done, d_r * done)
            assert near(o, arc(g, cpr, d_l * frames, d_r * frames)), (r_l, r_r, d_l, d_r, frames, o.x, o.y, o.theta)


def test_turning_in_place_moves_nothing_but_the_heading():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 390)
    feed(o, -11, 11, 300)
    assert abs(o.x) <= TOL and abs(o.y) <= TOL
    assert abs(o.theta - 2.0 * math.pi * 0.035 * 22 * 300 / 390 / 0.2) <= TOL


def test_a_full_circle_returns_to_the_start():
    # r 0.05 m, L 0.2 m, 400 counts a turn: 1600 counts of difference are exactly one turn of the robot
    g = Geometry(0.05, 0.05, 0.2)
    o = started(g, 400)
    feed(o, 20, 36, 100)
    assert abs(o.theta - 2.0 * math.pi) <= TOL
    assert abs(o.x) <= TOL and abs(o.y) <= TOL
    assert abs(o.heading()) <= TOL or abs(abs(o.heading()) - 2.0 * math.pi) <= TOL
    feed(o, 20, 36, 50, 2000, 3600)  # half a turn more: the far side of the circle, 2 R away
    r = 0.5 * (20 + 36) / (36 - 20) * 0.2
    assert abs(o.x) <= TOL and abs(o.y - 2.0 * r) <= TOL


def test_backwards_with_negative_counts():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 390, 5, 5)
    feed(o, -13, -13, 100, 5, 5)  # the totals cross zero and go negative
    assert o.x < 0.0 and near(o, arc(g, 390, -1300, -1300))
    o2 = started(g, 390)
    feed(o2, -10, -14, 80)  # reversing along an arc
    assert near(o2, arc(g, 390, -800, -1120))
    feed(o2, 10, 14, 80, -800, -1120)  # and forwards again along the same arc: back where it started
    assert near(o2, (0.0, 0.0, 0.0))


def test_a_long_run_of_quantised_counts_stays_within_a_count_of_the_closed_form():
    # 10^5 frames at 50 Hz (33 minutes, 100 laps of a 0.91 m circle, 570 m): the counts are the floor of each
    # wheel's continuous angle (317/35 and 395/35 counts a frame, 7.3 and 9.1 rad/s: a lap in exactly 1000 frames),
    # so each frame's arc differs from the true one by up to a count per wheel. The heading comes from the totals,
    # so it is off by less than one count's worth (k / L) however long the run; x and y add one exact-arc step a
    # frame and stay within 2 counts of wheel travel (1.1 mm). The counts and the closed form's angle are exact in
    # ints (the floats' n * 0.02 s and w * t at 630 rad were a count and 4e-4 rad off on the board); only theta's
    # own rounding at 630 rad remains, 2 ulps of it (6e-4 rad on the board's 30-bit floats, 3e-13 in double).
    g = Geometry(0.035, 0.035, 0.2)
    cpr = 390
    lap = 1000  # frames: (395 - 317) / 35 counts a frame of difference is a turn in 1000 frames (cpr L / r counts)
    o = started(g, cpr)
    r = 0.035 * (317 + 395) * lap / (2.0 * cpr * 35)  # m: the circle's radius, the mean travel over the turn
    count_m = 2.0 * math.pi * 0.035 / cpr
    worst_pos = 0.0
    worst_head = 0.0
    for n in range(1, 100001):
        o.update(n * 317 // 35, n * 395 // 35)
        if n % 101 == 0 or n == 100000:
            th = 2.0 * math.pi * (n % lap) / lap  # reduced in ints: sin and cos of a small angle
            dx = o.x - r * math.sin(th)
            dy = o.y - r * (1.0 - math.cos(th))
            worst_pos = max(worst_pos, math.sqrt(dx * dx + dy * dy))
            worst_head = max(worst_head, abs(o.theta - 2.0 * math.pi * n / lap))
    assert o.updates == 100000 and o.jumps == 0
    assert worst_head < count_m / 0.2 + 2.0 * EPS * o.theta, worst_head
    assert worst_pos < 2.0 * count_m, worst_pos


def test_the_jump_guard_skips_an_impossible_step():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 390)
    o.set_limit(40.0, 0.02)  # 4x what 40 rad/s moves in a frame (198.6 counts), plus 64
    m = o.max_step
    assert m == int(4.0 * 40.0 * 0.02 * 390 / (2.0 * math.pi)) + 64 == 262
    c = feed(o, m, m, 1)  # the largest step allowed is integrated
    assert o.jumps == 0 and o.updates == 1
    x = o.x
    o.update(c[0] + m + 1, c[1])  # one count more on one wheel is a jump: skipped, the pose kept
    assert o.jumps == 1 and o.updates == 1 and o.x == x and o.theta == 0.0
    o.update(3, -2)  # a slave that rebooted: its counts start again near zero
    assert o.jumps == 2 and o.x == x and o.theta == 0.0
    feed(o, 10, 10, 5, 3, -2)  # and the frames after it integrate from there
    assert o.updates == 6 and abs(o.x - x - 50 * 2.0 * math.pi * 0.035 / 390) <= TOL and o.theta == 0.0


def test_without_a_limit_every_step_is_integrated():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 390)
    o.update(100000, 100000)
    assert o.jumps == 0 and o.updates == 1 and o.x > 50.0


def test_resync_makes_the_next_frame_the_reference():
    g = Geometry(0.035, 0.035, 0.2)
    o = started(g, 390)
    feed(o, 10, 10, 3)
    x = o.x
    o.resync()
    o.update(-5000, 7000)
    assert o.x == x and o.updates == 3
    feed(o, 10, 10, 3, -5000, 7000)
    assert abs(o.x - 2.0 * x) <= TOL and abs(o.theta) <= TOL


def test_counts_per_rev_follows_the_decode_mode():
    g = Geometry(0.035, 0.035, 0.2)
    a = started(g, 390)
    b = started(g, 390)
    b.set_counts_per_rev(1560)  # x4: four times the counts for the same travel
    feed(a, 10, 12, 100)
    feed(b, 40, 48, 100)
    assert abs(a.x - b.x) <= TOL and abs(a.y - b.y) <= TOL and abs(a.theta - b.theta) <= TOL


def test_wrap():
    pi = math.pi
    assert wrap(pi) == pi and wrap(-pi) == pi  # the float pi is the top of the range, its negative is not in it
    for a, want in ((0.0, 0.0), (3.0 * pi, pi), (-3.0 * pi, pi), (0.5, 0.5), (-0.5, -0.5),
                    (2.0 * pi + 0.25, 0.25), (-2.0 * pi - 0.25, -0.25), (101.0 * pi + 0.1, -pi + 0.1)):
        # a itself is rounded: 3.0 * pi is 1.4e-6 above three of the board's pi, whose wrap is -pi + 1.4e-6, the
        # other end of the range from pi, so the check is on the circle, within the input's two roundings
        d = wrap(a) - want
        if d > pi:
            d -= 2.0 * pi
        elif d < -pi:
            d += 2.0 * pi
        assert abs(d) < 1e-9 + 2.0 * EPS * (1.0 + abs(a)), (a, wrap(a), want)
    for k in range(-200, 201):
        a = wrap(0.1 * k)
        assert -pi < a <= pi
        tol = 1e-9 + 2.0 * EPS * (1.0 + 0.1 * abs(k))  # fmod by the float 2 pi: 3e-7 rad a turn on the board
        assert abs(math.sin(a) - math.sin(0.1 * k)) < tol and abs(math.cos(a) - math.cos(0.1 * k)) < tol
