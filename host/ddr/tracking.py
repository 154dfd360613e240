# Tracking metrics of a robot run against its reference: cross-track error, corner overshoot, time lower bounds.
import math

import numpy as np

from ddr.errors import DdrError

_CHUNK = 1 << 15  # position x segment pairs per block of the nearest-point search (256 KB arrays stay in cache)


def wrap(a):
    """Angle(s) wrapped to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=float), 2 * math.pi)


def _polyline(xy):
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if xy.shape[0] == 0:
        raise ValueError("the reference polyline has no points")
    return xy


def nearest(x, y, xy):
    """For each position, the distance to the nearest point of the polyline xy (N x 2, N >= 1) and the index of the
    segment it lies on (0 for a single point; the first segment of a tie)."""
    xy = _polyline(xy)
    q = np.stack(np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float)), axis=-1)
    shape = q.shape[:-1]
    q = q.reshape(-1, 2)
    a = xy[:-1] if xy.shape[0] > 1 else xy
    ab = np.diff(xy, axis=0) if xy.shape[0] > 1 else np.zeros((1, 2))
    ab2 = (ab * ab).sum(axis=1)
    inv = np.divide(1.0, ab2, out=np.zeros_like(ab2), where=ab2 > 0)  # a zero-length segment is its start point
    ax, ay, bx, by = a[:, 0], a[:, 1], ab[:, 0], ab[:, 1]
    bxi, byi = bx * inv, by * inv
    dist = np.empty(q.shape[0])
    seg = np.empty(q.shape[0], dtype=int)
    step = max(1, _CHUNK // a.shape[0])
    for i in range(0, q.shape[0], step):
        dx = q[i:i + step, 0, None] - ax  # rows x segments
        dy = q[i:i + step, 1, None] - ay
        s = dx * bxi + dy * byi  # where the nearest point lies along the segment, 0..1
        np.clip(s, 0.0, 1.0, out=s)
        dx -= s * bx
        dy -= s * by
        d2 = dx * dx
        d2 += dy * dy
        k = d2.argmin(axis=1)
        seg[i:i + step] = k
        dist[i:i + step] = np.sqrt(d2[np.arange(k.size), k])
    return dist.reshape(shape), seg.reshape(shape)


def cross_track(x, y, xy):
    """Distance (m) from each position to the nearest point of the polyline xy (N x 2; a single point is allowed)."""
    return nearest(x, y, xy)[0]


def segment_headings(xy):
    """Heading (rad) of each segment; a zero-length segment takes the previous heading (the next for leading ones)."""
    d = np.diff(_polyline(xy), axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    ok = np.hypot(d[:, 0], d[:, 1]) > 0
    if not ok.any():
        return np.zeros(h.size)
    idx = np.where(ok, np.arange(h.size), 0)
    idx = np.maximum.accumulate(idx)
    idx[: int(np.argmax(ok))] = int(np.argmax(ok))
    return h[idx]


def turn_angles(xy):
    """Signed heading change (rad, in (-pi, pi], left positive) at each interior vertex: N - 2 values."""
    return wrap(np.diff(segment_headings(xy)))


def path_length(xy):
    return float(np.hypot(*np.diff(_polyline(xy), axis=0).T).sum())


def time_lower_bound_point(start_xy, start_theta, goal_xy, r, L, w_max, final_heading=None):
    """Least time (s) to reach goal_xy from the start pose with |wheel speed| <= w_max: turn in place onto the line
    to the goal (driving forward or reversed, whichever turns less), drive straight; with final_heading, turn in
    place onto it at the goal, the direction of driving then chosen to minimise both turns together."""
    dx, dy = goal_xy[0] - start_xy[0], goal_xy[1] - start_xy[1]
    d = math.hypot(dx, dy)
    if d == 0:
        turn = 0.0 if final_heading is None else abs(float(wrap(final_heading - start_theta)))
    else:
        bearing = math.atan2(dy, dx)
        turns = []
        for drive in (bearing, bearing + math.pi):  # forward, reversed
            t = abs(float(wrap(drive - start_theta)))
            if final_heading is not None:
                t += abs(float(wrap(final_heading - drive)))
            turns.append(t)
        turn = min(turns)
    return (d + 0.5 * L * turn) / (r * w_max)


def time_lower_bound_path(xy, r, L, w_max, start_theta=None):
    """Least time (s) to drive the polyline forward with |wheel speed| <= w_max: (S + (L/2)*Theta)/(r*w_max), Theta
    the sum of |turn angles| plus, with start_theta, the turn in place onto the first segment."""
    theta = float(np.abs(turn_angles(xy)).sum())
    if start_theta is not None and _polyline(xy).shape[0] > 1:
        theta += abs(float(wrap(segment_headings(xy)[0] - start_theta)))
    return (path_length(xy) + 0.5 * L * theta) / (r * w_max)


def corner_overshoot(x, y, xy, corners):
    """Largest distance (m) to the polyline of the positions that ran past each corner vertex on its outer side;
    returns (max over corners, per-corner list). See docs/tracking.md for the region a corner owns."""
    xy = _polyline(xy)
    q = np.stack([np.ravel(x), np.ravel(y)], axis=1).astype(float)
    per = []
    for c in corners:
        c = int(c)
        if not 0 < c < xy.shape[0] - 1:
            raise ValueError("corner %d is not an interior vertex of a %d-point polyline" % (c, xy.shape[0]))
        p, leg_in, leg_out = xy[c], xy[c] - xy[c - 1], xy[c + 1] - xy[c]
        n_in, n_out = math.hypot(*leg_in), math.hypot(*leg_out)
        if n_in == 0 or n_out == 0:
            raise ValueError("corner %d has a zero-length leg" % c)
        d_in, d_out = leg_in / n_in, leg_out / n_out
        s = 1.0 if d_in[0] * d_out[1] - d_in[1] * d_out[0] >= 0 else -1.0  # left +1, right -1
        e = q - p
        inside = np.hypot(e[:, 0], e[:, 1]) < 0.4 * min(n_in, n_out)
        beyond = e @ d_in > 0
        outer = (d_out[0] * e[:, 1] - d_out[1] * e[:, 0]) * s <= 0
        m = inside & beyond & outer
        per.append(float(cross_track(q[m, 0], q[m, 1], xy).max()) if m.any() else 0.0)
    return (max(per) if per else 0.0), per


def _column(trace, name, default=None):
    """The column as a float array; default when the trace has no such column, DdrError if there is no default."""
    try:
        return np.asarray(trace[name], dtype=float)
    except (KeyError, ValueError, IndexError):
        if default is None:
            raise DdrError("the trace has no %s column" % name) from None
        return default


def summary(trace, reference, geometry, w_max, duty_limit=1023):
    """The metrics of one run (see docs/tracking.md): trace indexable by column name, reference a dict with kind,
    xy, corners, goal, start; geometry with wheel_radius_m and wheel_separation_m; w_max in rad/s."""
    t = _column(trace, "t_s")
    if t.size == 0:
        raise DdrError("the trace has no rows")
    rows = np.nonzero(_column(trace, "active", np.ones(t.size)) > 0.5)[0]
    if rows.size == 0:
        raise DdrError("the trace has no active rows (the goal was never being executed)")
    act = slice(int(rows[0]), int(rows[-1]) + 1)  # the active span, first to last active row
    x, y, th = (_column(trace, c) for c in ("x_m", "y_m", "theta_rad"))
    x_odom, y_odom = _column(trace, "x_odom_m", np.array([])), _column(trace, "y_odom_m", np.array([]))
    xy = _polyline(reference["xy"])
    r, L = geometry["wheel_radius_m"], geometry["wheel_separation_m"]
    goal = reference.get("goal")
    goal = tuple(xy[-1]) if goal is None else tuple(float(v) for v in goal)
    start = reference.get("start")
    start = (x[act][0], y[act][0], th[act][0]) if start is None else tuple(float(v) for v in start)
    err, seg = nearest(x[act], y[act], xy)
    if reference["kind"] == "point":
        heading = goal[2] if len(goal) > 2 else None
        bound = time_lower_bound_point(start[:2], start[2], goal[:2], r, L, w_max, heading)
        heading_rms = None
    else:
        bound = time_lower_bound_path(xy, r, L, w_max, start[2])
        heading_rms = None
        if xy.shape[0] > 1:
            heading_rms = float(np.sqrt(np.mean(wrap(th[act] - segment_headings(xy)[seg]) ** 2)))
    corners = list(reference.get("corners") or [])
    sat_l = np.abs(_column(trace, "duty_l")[act]) >= duty_limit
    sat_r = np.abs(_column(trace, "duty_r")[act]) >= duty_limit
    duration = float(t[act][-1] - t[act][0])
    return {
        "duration_s": duration,
        "rms_error_m": float(np.sqrt(np.mean(err * err))),
        "max_error_m": float(err.max()),
        "final_error_m": math.hypot(x[-1] - goal[0], y[-1] - goal[1]),
        "corner_overshoot_m": corner_overshoot(x[act], y[act], xy, corners)[0] if corners else None,
        "time_lower_bound_s": bound,
        "time_ratio": duration / bound if bound > 0 else None,
        "saturated_fraction": float((sat_l | sat_r).mean()),
        "saturated_fraction_l": float(sat_l.mean()),
        "saturated_fraction_r": float(sat_r.mean()),
        "odometry_error_m": math.hypot(x_odom[-1] - x[-1], y_odom[-1] - y[-1]) if x_odom.size and y_odom.size
        else None,
        "heading_rms_rad": heading_rms,
    }
