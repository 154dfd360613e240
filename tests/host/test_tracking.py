# Tracking metrics against hand-computed cases and the lower-bound table of reference/control.md section 5.
import math

import numpy as np
import pytest

from ddr import tracking
from ddr.errors import DdrError

R, L, W_MAX = 0.035, 0.2, 15.0  # control.md's example robot: 0.525 m/s, 5.25 rad/s at most
V_MAX = R * W_MAX
L_SHAPE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
ZIGZAG = np.array([[0, 0], [0.5, 0], [0.5, 0.5], [1.0, 0.5], [1.0, 1.0]])


def test_cross_track_is_the_distance_to_the_nearest_point_of_the_polyline():
    x = np.array([0.5, 2.0, -3.0, 1.5, 1.0, 0.7])
    y = np.array([0.2, 0.5, 4.0, -0.5, 0.0, 0.9])
    # above the first leg; beside the second; beyond the start vertex (3-4-5); beyond the corner; on it; nearer the
    # second leg than the first
    expected = [0.2, 1.0, 5.0, math.sqrt(0.5), 0.0, 0.3]
    assert tracking.cross_track(x, y, L_SHAPE) == pytest.approx(expected)


def test_cross_track_to_a_single_point_and_the_shape_of_the_answer():
    assert tracking.cross_track(np.array([4.0, 1.0]), np.array([5.0, 1.0]), [[1.0, 1.0]]) == pytest.approx([5, 0])
    assert tracking.cross_track(3.0, 4.0, [[0.0, 0.0]]) == pytest.approx(5.0)
    d = tracking.cross_track(np.zeros((2, 3)), np.ones((2, 3)), L_SHAPE)
    assert d.shape == (2, 3) and d == pytest.approx(np.ones((2, 3)))


def test_cross_track_in_chunks_gives_the_unchunked_answer(monkeypatch):
    rng = np.random.default_rng(1)
    t = np.linspace(0, 2 * np.pi, 1001)
    path = np.c_[0.5 * np.sin(t), 0.5 * np.sin(t) * np.cos(t)]  # 1000 segments
    q = rng.uniform(-0.7, 0.7, (10_000, 2))
    chunked = tracking.cross_track(q[:, 0], q[:, 1], path)
    monkeypatch.setattr(tracking, "_CHUNK", 10**8)
    assert np.array_equal(chunked, tracking.cross_track(q[:, 0], q[:, 1], path))
    # against a point-by-point reference on a few of them
    for i in range(0, 10_000, 1000):
        a, b = path[:-1], path[1:]
        s = np.clip(((q[i] - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0, 1)
        assert chunked[i] == pytest.approx(np.hypot(*(a + s[:, None] * (b - a) - q[i]).T).min())


def test_turn_angles_are_signed_and_wrapped():
    assert tracking.turn_angles([[0, 0], [1, 0], [1, 1], [0, 1]]) == pytest.approx([math.pi / 2, math.pi / 2])
    assert tracking.turn_angles([[0, 0], [1, 0], [1, -1]]) == pytest.approx([-math.pi / 2])
    c, s = math.cos(math.radians(120)), math.sin(math.radians(120))
    assert tracking.turn_angles([[0, 0], [1, 0], [1 + c, s]]) == pytest.approx([math.radians(120)])
    assert tracking.turn_angles([[0, 0], [1, 0], [0, 0]]) == pytest.approx([math.pi])  # a reversal is +pi
    # a repeated vertex turns nothing itself; the turn is counted once, where the next real segment starts
    assert tracking.turn_angles([[0, 0], [1, 0], [1, 0], [1, 1]]) == pytest.approx([0, math.pi / 2])
    assert tracking.turn_angles([[0, 0], [1, 0]]).size == 0
    assert tracking.wrap(np.array([-math.pi, 3 * math.pi, 0.5])) == pytest.approx([math.pi, math.pi, 0.5])


def test_path_length():
    assert tracking.path_length([[0, 0], [3, 4], [3, 5]]) == pytest.approx(6.0)
    assert tracking.path_length([[1, 1]]) == 0.0


@pytest.mark.parametrize("goal, expected", [((1, 0), 1.905), ((0, 1), 2.204)])
def test_point_bound_matches_the_table(goal, expected):
    assert tracking.time_lower_bound_point((0, 0), 0.0, goal, R, L, W_MAX) == pytest.approx(expected, abs=5e-4)


def test_point_bound_reverses_when_that_turns_less():
    # behind the robot: reverse straight there, no turn
    assert tracking.time_lower_bound_point((0, 0), 0.0, (-1, 0), R, L, W_MAX) == pytest.approx(1 / V_MAX)
    # at 135 degrees: a 45-degree turn and reverse
    b = tracking.time_lower_bound_point((1, 1), math.pi / 2, (1 - 2**-0.5, 1 + 2**-0.5), R, L, W_MAX)
    assert b == pytest.approx((1 + 0.1 * math.pi / 4) / V_MAX)


def test_point_bound_with_a_final_heading():
    # ahead, then face left at the goal
    b = tracking.time_lower_bound_point((0, 0), 0.0, (1, 0), R, L, W_MAX, final_heading=math.pi / 2)
    assert b == pytest.approx((1 + 0.1 * math.pi / 2) / V_MAX)
    # behind, keeping the start heading: reverse, no turn at all
    assert tracking.time_lower_bound_point((0, 0), 0.0, (-1, 0), R, L, W_MAX, 0.0) == pytest.approx(1 / V_MAX)
    # goal at 80 degrees, to be faced away from at the end: forward costs 80 + 180 degrees of turning, reversed
    # 100 + 0, and the bound takes the cheaper plan
    g = (math.cos(math.radians(80)), math.sin(math.radians(80)))
    b = tracking.time_lower_bound_point((0, 0), 0.0, g, R, L, W_MAX, final_heading=math.radians(260))
    assert b == pytest.approx((1 + 0.1 * math.radians(100)) / V_MAX)


def test_point_bound_without_distance_is_the_turn():
    assert tracking.time_lower_bound_point((1, 1), 0.3, (1, 1), R, L, W_MAX) == 0.0
    b = tracking.time_lower_bound_point((1, 1), 0.0, (1, 1), R, L, W_MAX, final_heading=-math.pi / 2)
    assert b == pytest.approx(0.1 * math.pi / 2 / V_MAX)


def test_path_bound_matches_the_table():
    t = np.linspace(0, 2 * np.pi, 2001)
    circle = np.c_[0.5 * np.cos(t), 0.5 * np.sin(t)]
    assert tracking.time_lower_bound_path(circle, R, L, W_MAX, start_theta=math.pi / 2) == pytest.approx(7.18, abs=5e-3)
    gerono = np.c_[0.5 * np.sin(t), 0.5 * np.sin(t) * np.cos(t)]
    assert tracking.path_length(gerono) == pytest.approx(3.05, abs=5e-3)
    assert np.abs(tracking.turn_angles(gerono)).sum() == pytest.approx(3 * math.pi, rel=1e-4)
    assert tracking.time_lower_bound_path(gerono, R, L, W_MAX, start_theta=math.pi / 4) == pytest.approx(7.60, abs=5e-3)
    assert tracking.time_lower_bound_path(ZIGZAG, R, L, W_MAX, start_theta=0.0) == pytest.approx(4.71, abs=5e-3)


def test_path_bound_adds_the_initial_turn():
    free = tracking.time_lower_bound_path(ZIGZAG, R, L, W_MAX)
    assert free == pytest.approx((2 + 0.1 * 1.5 * math.pi) / V_MAX)
    facing_up = tracking.time_lower_bound_path(ZIGZAG, R, L, W_MAX, start_theta=math.pi / 2)
    assert facing_up - free == pytest.approx(0.1 * math.pi / 2 / V_MAX)


def _late_brake(corner_xy, d_in, d_out, delta, n=200):
    """Straight along d_in up to delta past the corner, a turn in place there, then straight to 0.4 m along d_out."""
    p, d_in, d_out = np.asarray(corner_xy, float), np.asarray(d_in, float), np.asarray(d_out, float)
    s = np.linspace(-0.4, delta, n)[:, None]
    a = p + s * d_in
    turn = np.repeat(a[-1:], 20, axis=0)
    u = np.linspace(0, 1, n)[:, None]
    b = a[-1] + u * (p + 0.4 * d_out - a[-1])
    q = np.concatenate([a, turn, b])
    return q[:, 0], q[:, 1]


@pytest.mark.parametrize("turn_deg, side", [(90, 1), (90, -1), (120, 1), (120, -1)])
def test_corner_overshoot_of_a_late_brake_is_how_late(turn_deg, side):
    a = math.radians(turn_deg) * side
    d_out = (math.cos(a), math.sin(a))
    xy = np.array([[0, 0], [1, 0], [1 + d_out[0], d_out[1]]])
    x, y = _late_brake((1, 0), (1, 0), d_out, 0.03)
    worst, per = tracking.corner_overshoot(x, y, xy, [1])
    assert worst == pytest.approx(0.03) and per == pytest.approx([0.03])


def test_cutting_a_corner_on_the_inside_counts_nothing():
    u = np.linspace(0, math.pi / 2, 50)
    # straight in, a quarter circle of 0.2 m inside the corner at (1, 0), straight out
    x = np.concatenate([np.linspace(0, 0.8, 50), 0.8 + 0.2 * np.sin(u), np.ones(50)])
    y = np.concatenate([np.zeros(50), 0.2 - 0.2 * np.cos(u), np.linspace(0.2, 1, 50)])
    assert tracking.corner_overshoot(x, y, L_SHAPE, [1]) == (0.0, [0.0])


def test_corner_overshoot_counts_the_outside_of_the_outgoing_leg_near_the_corner_only():
    # swinging 2 cm wide of the outgoing leg 0.1 m after the corner counts; 5 cm wide 0.6 m on does not (outside the
    # corner's 0.4 m neighbourhood)
    assert tracking.corner_overshoot([1.02], [0.1], L_SHAPE, [1])[0] == pytest.approx(0.02)
    assert tracking.corner_overshoot([1.05], [0.6], L_SHAPE, [1])[0] == 0.0
    # before the corner (however far off) is not overshoot
    assert tracking.corner_overshoot([0.9], [-0.1], L_SHAPE, [1])[0] == 0.0


def test_corner_overshoot_per_corner_and_the_worst():
    x1, y1 = _late_brake((0.5, 0.0), (1, 0), (0, 1), 0.01)
    x2, y2 = _late_brake((0.5, 0.5), (0, 1), (1, 0), 0.04)
    worst, per = tracking.corner_overshoot(np.r_[x1, x2], np.r_[y1, y2], ZIGZAG, [1, 2, 3])
    assert per == pytest.approx([0.01, 0.04, 0.0])
    assert worst == pytest.approx(0.04)
    assert tracking.corner_overshoot(x1, y1, ZIGZAG, []) == (0.0, [])
    with pytest.raises(ValueError):
        tracking.corner_overshoot(x1, y1, ZIGZAG, [4])


def _trace(n=101, dt=0.01, **cols):
    t = np.arange(n) * dt
    base = {c: np.zeros(n) for c in ("setpoint_l", "setpoint_r", "omega_l", "omega_r", "duty_l", "duty_r",
                                     "count_l", "count_r", "omega_true_l", "omega_true_r", "x_m", "y_m",
                                     "theta_rad", "x_odom_m", "y_odom_m", "theta_odom_rad", "active")}
    base["t_s"] = t
    base.update(cols)
    return base


GEOMETRY = {"wheel_radius_m": R, "wheel_separation_m": L}


def test_summary_of_a_straight_path_run():
    n = 101
    active = np.zeros(n)
    active[10:91] = 1.0  # 81 rows, 0.10 s to 0.90 s
    x = np.clip(np.linspace(-0.125, 1.125, n), 0, 1.0)
    y = np.full(n, 0.02)
    y[5] = 0.5  # before the start: not counted
    y[-1] = 0.03  # where the robot came to rest
    duty_l, duty_r = np.zeros(n), np.zeros(n)
    duty_l[20:28] = 1023  # 8 rows
    duty_r[26:30] = -1023  # 4 rows, 2 of them with the left
    duty_r[95:] = -1023  # after arrival: not counted
    theta = np.full(n, 0.1)
    trace = _trace(n, active=active, x_m=x, y_m=y, theta_rad=theta, duty_l=duty_l, duty_r=duty_r,
                   x_odom_m=x + 0.003, y_odom_m=y + 0.004)
    ref = {"kind": "path", "xy": np.array([[0, 0], [1, 0]]), "corners": [], "goal": (1.0, 0.0),
           "start": (0.0, 0.0, 0.0)}
    m = tracking.summary(trace, ref, GEOMETRY, W_MAX)
    assert m["duration_s"] == pytest.approx(0.8)
    assert m["rms_error_m"] == pytest.approx(0.02) and m["max_error_m"] == pytest.approx(0.02)
    assert m["final_error_m"] == pytest.approx(0.03)
    assert m["corner_overshoot_m"] is None
    assert m["time_lower_bound_s"] == pytest.approx(1 / V_MAX)
    assert m["time_ratio"] == pytest.approx(0.8 * V_MAX)
    assert m["saturated_fraction"] == pytest.approx(10 / 81)
    assert m["saturated_fraction_l"] == pytest.approx(8 / 81) and m["saturated_fraction_r"] == pytest.approx(4 / 81)
    assert m["odometry_error_m"] == pytest.approx(0.005)
    assert m["heading_rms_rad"] == pytest.approx(0.1)


def test_summary_of_a_point_run_uses_the_point_bound():
    n = 51
    trace = _trace(n, active=np.r_[np.ones(41), np.zeros(10)], x_m=np.zeros(n), y_m=np.linspace(0, 1.004, n),
                   theta_rad=np.full(n, math.pi / 2))
    ref = {"kind": "point", "xy": np.array([[0, 0], [0, 1]]), "corners": [], "goal": (0.0, 1.0),
           "start": (0.0, 0.0, 0.0)}
    m = tracking.summary(trace, ref, GEOMETRY, W_MAX)
    assert m["time_lower_bound_s"] == pytest.approx(2.204, abs=5e-4)
    assert m["duration_s"] == pytest.approx(0.4)
    assert m["final_error_m"] == pytest.approx(0.004)
    assert m["max_error_m"] == 0.0 and m["saturated_fraction"] == 0.0
    assert m["corner_overshoot_m"] is None and m["heading_rms_rad"] is None
    # a goal heading adds the turn onto it at the goal
    ref["goal"] = (0.0, 1.0, 0.0)
    assert tracking.summary(trace, ref, GEOMETRY, W_MAX)["time_lower_bound_s"] == pytest.approx(
        (1 + 0.1 * math.pi) / V_MAX)


def test_summary_measures_corner_overshoot_when_the_reference_has_corners():
    x1, y1 = _late_brake((0.5, 0.0), (1, 0), (0, 1), 0.015)
    n = x1.size
    trace = _trace(n, active=np.ones(n), x_m=x1, y_m=y1)
    ref = {"kind": "path", "xy": ZIGZAG, "corners": [1, 2, 3], "goal": (1.0, 1.0), "start": (0.0, 0.0, 0.0)}
    m = tracking.summary(trace, ref, GEOMETRY, W_MAX)
    assert m["corner_overshoot_m"] == pytest.approx(0.015)
    assert m["max_error_m"] == pytest.approx(0.015)  # the overshoot is the farthest it gets from the path
    assert m["time_lower_bound_s"] == pytest.approx(4.71, abs=5e-3)


def test_summary_reads_a_sim_trace_without_active_or_odometry_columns():
    from sim.trace import Trace

    cols = ("t_s", "duty_l", "duty_r", "x_m", "y_m", "theta_rad")
    tr = Trace(cols)
    for i in range(11):
        tr.append([0.1 * i, 0, 1023 if i < 3 else 0, 0.1 * i, 0.0, 0.0])
    ref = {"kind": "path", "xy": np.array([[0, 0], [1, 0]]), "corners": [], "goal": None, "start": None}
    m = tracking.summary(tr, ref, GEOMETRY, W_MAX)
    assert m["duration_s"] == pytest.approx(1.0)  # every row counts as active
    assert m["saturated_fraction"] == pytest.approx(3 / 11) and m["saturated_fraction_l"] == 0.0
    assert m["final_error_m"] == pytest.approx(0.0) and m["odometry_error_m"] is None


def test_summary_refuses_a_trace_that_never_runs_or_lacks_the_pose():
    trace = _trace(5)
    ref = {"kind": "path", "xy": np.array([[0, 0], [1, 0]]), "corners": []}
    with pytest.raises(DdrError, match="no active rows"):
        tracking.summary(trace, ref, GEOMETRY, W_MAX)
    trace["active"][:] = 1.0
    del trace["theta_rad"]
    with pytest.raises(DdrError, match="no theta_rad column"):
        tracking.summary(trace, ref, GEOMETRY, W_MAX)
