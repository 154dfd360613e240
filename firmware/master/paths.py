# Paths the master follows: polylines (circle, Gerono lemniscate, zig-zag, any waypoint list) and their speed profile.
#
# A Path holds its vertices in float arrays (4 bytes each on the board), the
# arc length at each vertex, and the fastest speed allowed there: the wheel-speed bound on the curve,
# v*(s) = r w_max / (1 + |k| L / 2) (reference/control.md section 5), any speed the waypoints ask for, and the
# linear acceleration budget both ways (a forward pass from the entry speed and a backward one to the exit speed).
# Curvature at a vertex is its turn angle over the mean length of its two segments (1/R on a sampled circle).
# docs/tracking.md has the why of every choice.
import math
from array import array

MAX_POINTS = 100  # vertices in one path: 4 float arrays (5 with waypoint speeds), 1.6 KB of RAM (docs/memory.md)
STEP_M = 0.02  # sampling of the generated curves


def dist(dx, dy):
    """sqrt(dx^2 + dy^2): MicroPython's math has no hypot."""
    return math.sqrt(dx * dx + dy * dy)


class Path:
    def __init__(self, xs, ys, speeds):
        """xs, ys: sequences of vertex coordinates (m), at least 2, no two consecutive equal; speeds: per-vertex
        speed limits (m/s) or None. Or xs an int n: room for n vertices, which the caller writes into x and y and
        then close()s (the generators do: no list of the points ever exists, RAM the board does not have)."""
        n = xs if isinstance(xs, int) else len(xs)
        if n < 2 or n > MAX_POINTS or (not isinstance(xs, int) and n != len(ys)):
            raise ValueError("a path needs 2 to %d vertices" % MAX_POINTS)
        self.n = n
        z = bytes(4 * n)  # n float zeros as raw bytes: no list of n floats on the way (array copies them)
        self.x = array("f", z)
        self.y = array("f", z)
        self.s = array("f", z)  # arc length at each vertex, m
        self.v = array("f", z)  # speed limit at each vertex after profiling, m/s
        del z
        self.accel = 1.0
        self._top = 0.0
        self._half = 0.0
        self.length = 0.0
        self.user_v = None
        if speeds is not None:
            if len(speeds) != n:
                raise ValueError("a path's speeds need one value per vertex")
            self.user_v = array("f", speeds)
        if not isinstance(xs, int):
            for i in range(n):
                self.x[i] = xs[i]
                self.y[i] = ys[i]
            self.close(0)

    def close(self, n):
        """Arc lengths from the vertices (the first n of them, if given); checks them."""
        if n:
            if not 2 <= n <= len(self.x):
                raise ValueError("a path needs at least 2 vertices")
            self.n = n
        x = self.x
        y = self.y
        acc = 0.0
        self.s[0] = 0.0
        for i in range(1, self.n):
            d = dist(x[i] - x[i - 1], y[i] - y[i - 1])
            if not d > 1e-4:
                raise ValueError("a path's consecutive vertices must be at least 0.1 mm apart")
            acc += d
            self.s[i] = acc
        self.length = acc
        return self

    def heading(self, i):
        """Heading of segment i (vertex i to i + 1), rad."""
        return math.atan2(self.y[i + 1] - self.y[i], self.x[i + 1] - self.x[i])

    def turn(self, i):
        """Signed heading change at interior vertex i, rad in (-pi, pi]."""
        a = self.heading(i) - self.heading(i - 1)
        while a > math.pi:
            a -= 2.0 * math.pi
        while a <= -math.pi:
            a += 2.0 * math.pi
        return a

    def profile(self, geometry, w_max, accel, v_start, v_end):
        """Fill self.v: the fastest speed at each vertex within the curve bound, the waypoints' speeds, and
        `accel` (m/s^2) from v_start at the first vertex and down to v_end at the last. (The follower limits the
        acceleration from rest in time, so v_start defaults to no limit: a profile from 0 at s = 0 never starts.)"""
        self.accel = accel
        self._top = geometry.top_speed(w_max)
        self._half = 0.5 * geometry.sep
        n = self.n
        v = self.v
        s = self.s
        for i in range(n):
            v[i] = self.limit(i)
        if v_start < v[0]:
            v[0] = v_start
        if v_end < v[n - 1]:
            v[n - 1] = v_end
        two_a = 2.0 * accel
        for i in range(n - 2, -1, -1):  # backward: able to slow down to every later limit
            b = math.sqrt(v[i + 1] * v[i + 1] + two_a * (s[i + 1] - s[i]))
            if b < v[i]:
                v[i] = b
        for i in range(1, n):  # forward: able to reach it from the earlier ones
            f = math.sqrt(v[i - 1] * v[i - 1] + two_a * (s[i] - s[i - 1]))
            if f < v[i]:
                v[i] = f

    def limit(self, i):
        """Vertex i's limit before profiling (after profile() has been given the geometry): the curve bound and
        any waypoint speed, m/s."""
        lim = self._top
        n = self.n
        if 0 < i < n - 1:
            s = self.s
            k = abs(self.turn(i)) / (0.5 * (s[i + 1] - s[i - 1]))
            lim = lim / (1.0 + k * self._half)
        u = self.user_v
        if u is not None and u[i] < lim:
            lim = u[i]
        return lim

    def speed_at(self, i, s_now):
        """Profile speed at arc length s_now on segment i: within the segment's own limit, and at constant
        acceleration from the vertex before and towards the vertex after."""
        s = self.s
        v = self.v
        two_a = 2.0 * self.accel
        a = v[i + 1] * v[i + 1] + two_a * (s[i + 1] - s_now)  # still able to slow down to the next vertex's speed
        b = v[i] * v[i] + two_a * (s_now - s[i])
        if b < a:
            a = b
        # within the segment, the faster of its two vertices' profiled speeds: the forward and backward passes keep
        # each within its own limit, and a and b above hold it to them near either end
        c = v[i] if v[i] > v[i + 1] else v[i + 1]
        if c * c < a:
            a = c * c
        return math.sqrt(a) if a > 0.0 else 0.0


def circle(radius, x0=0.0, y0=0.0, th0=0.0, laps=1.0):
    """A circle through the start pose, tangent to its heading, turning left (radius < 0: right)."""
    if not 0.05 <= abs(radius) <= 50.0 or not 0.1 <= laps <= 10.0:
        raise ValueError("circle: the radius must be 0.05 to 50 m and laps 0.1 to 10")
    r = abs(radius)
    sign = 1.0 if radius > 0 else -1.0
    n = min(max(int(math.ceil(2.0 * math.pi * r * laps / STEP_M)), 4), MAX_POINTS - 1)  # chords: 4 .. MAX_POINTS - 1
    p = Path(n + 1, None, None)
    c = math.cos(th0)
    sn = math.sin(th0)
    for k in range(n + 1):
        a = 2.0 * math.pi * laps * k / n
        x = r * math.sin(a)  # laid out from the origin along +x, then turned by th0 and moved to (x0, y0)
        y = sign * r * (1.0 - math.cos(a))
        p.x[k] = x0 + c * x - sn * y
        p.y[k] = y0 + sn * x + c * y
    return p.close(0)


def lemniscate(a, x0=0.0, y0=0.0, th0=0.0):
    """Gerono's lemniscate x = a sin t, y = a sin t cos t (t: 0 .. 2 pi), turned so that it leaves the start pose
    along its heading: one lap of both lobes, back to the start."""
    if not 0.1 <= a <= 20.0:
        raise ValueError("lemniscate: the size a must be 0.1 to 20 m")
    n = min(max(int(math.ceil(6.1 * a / STEP_M)), 4), MAX_POINTS - 1)  # its length is 6.1 a
    p = Path(n + 1, None, None)
    rot = th0 - math.pi / 4.0  # its tangent at t = 0 is at +45 degrees
    c = math.cos(rot)
    sn = math.sin(rot)
    for k in range(n + 1):
        # the last vertex at t = 0, not at 2 pi: exactly the first (the board's rounding of 2 pi k / n and sin near
        # 2 pi left the lap open by 3.6e-6 a, 0.07 mm at a = 20 m)
        t = 2.0 * math.pi * (k % n) / n
        x = a * math.sin(t)
        y = x * math.cos(t)
        p.x[k] = x0 + c * x - sn * y
        p.y[k] = y0 + sn * x + c * y
    return p.close(0)


def zigzag_points(legs=4, leg_m=0.5, corner_deg=90.0, x0=0.0, y0=0.0, th0=0.0):
    """The corners of a zig-zag: `legs` straight legs of leg_m, turning by corner_deg alternately left and right,
    the first leg along the start heading. Returns (xs, ys) of legs + 1 points."""
    if not 1 <= legs <= 50 or not 0.05 <= leg_m <= 20.0 or not 10.0 <= corner_deg <= 170.0:
        raise ValueError("zig-zag: 1 to 50 legs of 0.05 to 20 m, corners of 10 to 170 degrees")
    turn = math.radians(corner_deg)
    xs = [x0]
    ys = [y0]
    h = th0
    for k in range(legs):
        xs.append(xs[-1] + leg_m * math.cos(h))
        ys.append(ys[-1] + leg_m * math.sin(h))
        h += turn if k % 2 == 0 else -turn
    return xs, ys


def rounded(xs, ys, radius):
    """The polyline with every corner replaced by an arc of `radius` tangent to both legs (each tangent point at
    most 45 % of the way along a leg): a path a wheel-speed-bounded robot can follow without stopping. Arcs are
    sampled every STEP_M (coarser if the whole would not fit in MAX_POINTS)."""
    n = len(xs)
    if n < 2 or n != len(ys):
        raise ValueError("a path needs at least 2 vertices")
    if n < 3 or radius <= 0.0:
        return Path(xs, ys, None)
    total = 0.0  # arc length of all the arcs, to size the sampling
    for i in range(1, n - 1):
        r, turn = _corner(xs, ys, i, radius)[2:4]
        total += abs(turn) * r
    room = MAX_POINTS - 2 - 2 * (n - 2)  # vertices left for finer arcs
    if room < 0:
        raise ValueError("a rounded path of %d corners needs more than %d vertices" % (n - 2, MAX_POINTS))
    step = STEP_M
    if total > 0.0 and total / step > room:
        step = total / room
    count = 2
    for i in range(1, n - 1):
        r, turn = _corner(xs, ys, i, radius)[2:4]
        count += 1 + max(int(math.ceil(abs(turn) * r / step)), 2)  # the arc's chords, at least 2
    p = Path(count if count <= MAX_POINTS else MAX_POINTS, None, None)
    px = p.x
    py = p.y
    px[0] = xs[0]
    py[0] = ys[0]
    m = 1
    for i in range(1, n - 1):
        sx, sy, r, turn, cx, cy = _corner(xs, ys, i, radius)
        if turn == 0.0:
            continue
        k = max(int(math.ceil(abs(turn) * r / step)), 2)
        a0 = math.atan2(sy - cy, sx - cx)
        for j in range(k + 1):
            a = a0 + turn * j / k
            qx = cx + r * math.cos(a)
            qy = cy + r * math.sin(a)
            if dist(qx - px[m - 1], qy - py[m - 1]) > 1e-3 and m < len(px) - 1:  # (an arc that ends where the next begins)
                px[m] = qx
                py[m] = qy
                m += 1
    if dist(xs[-1] - px[m - 1], ys[-1] - py[m - 1]) > 1e-3:
        px[m] = xs[-1]
        py[m] = ys[-1]
        m += 1
    return p.close(m)


def _corner(xs, ys, i, radius):
    """Corner i's arc: its start on the incoming leg, radius, signed turn, centre (turn 0: no corner)."""
    ax, ay = xs[i] - xs[i - 1], ys[i] - ys[i - 1]
    bx, by = xs[i + 1] - xs[i], ys[i + 1] - ys[i]
    la = dist(ax, ay)
    lb = dist(bx, by)
    if la < 1e-4 or lb < 1e-4:
        raise ValueError("a path's consecutive vertices must be at least 0.1 mm apart")
    ax, ay, bx, by = ax / la, ay / la, bx / lb, by / lb
    turn = math.atan2(ax * by - ay * bx, ax * bx + ay * by)
    if abs(turn) < 1e-3:
        return xs[i], ys[i], 0.0, 0.0, xs[i], ys[i]
    t = radius * math.tan(abs(turn) / 2.0)
    lim = 0.45 * (la if la < lb else lb)
    r = radius
    if t > lim:
        t = lim
        r = t / math.tan(abs(turn) / 2.0)
    sx, sy = xs[i] - ax * t, ys[i] - ay * t
    sign = 1.0 if turn > 0 else -1.0
    return sx, sy, r, turn, sx - sign * ay * r, sy + sign * ax * r  # centre: to the side the path turns to
