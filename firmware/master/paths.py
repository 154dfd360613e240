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

MAX_POINTS = 250  # vertices in one path: 5 float arrays, 5 KB of RAM at most (docs/memory.md)
STEP_M = 0.02  # sampling of the generated curves


def dist(dx, dy):
    """sqrt(dx^2 + dy^2): MicroPython's math has no hypot."""
    return math.sqrt(dx * dx + dy * dy)


class Path:
    def __init__(self, xs, ys, speeds=None):
        """xs, ys: sequences of vertex coordinates (m), at least 2, no two consecutive equal; speeds: per-vertex
        speed limits (m/s) or None."""
        n = len(xs)
        if n < 2 or n != len(ys) or n > MAX_POINTS:
            raise ValueError("a path needs 2 to %d vertices" % MAX_POINTS)
        self.n = n
        self.x = array("f", xs)
        self.y = array("f", ys)
        self.s = array("f", [0.0] * n)  # arc length at each vertex, m
        self.v = array("f", [0.0] * n)  # speed limit at each vertex after profiling, m/s
        self.cap = array("f", [0.0] * n)  # the limit before profiling: curve bound and waypoint speed, m/s
        self.accel = 1.0
        self.user_v = array("f", speeds) if speeds is not None else None
        if self.user_v is not None and len(self.user_v) != n:
            raise ValueError("a path's speeds need one value per vertex")
        acc = 0.0
        for i in range(1, n):
            d = dist(self.x[i] - self.x[i - 1], self.y[i] - self.y[i - 1])
            if not d > 1e-4:
                raise ValueError("a path's consecutive vertices must be at least 0.1 mm apart")
            acc += d
            self.s[i] = acc
        self.length = acc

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

    def profile(self, geometry, w_max, accel, v_start=1e9, v_end=0.0):
        """Fill self.v: the fastest speed at each vertex within the curve bound, the waypoints' speeds, and
        `accel` (m/s^2) from v_start at the first vertex and down to v_end at the last. (The follower limits the
        acceleration from rest in time, so v_start defaults to no limit: a profile from 0 at s = 0 never starts.)"""
        self.accel = accel
        n = self.n
        v = self.v
        top = geometry.top_speed(w_max)
        half = 0.5 * geometry.sep
        s = self.s
        for i in range(n):
            lim = top
            if 0 < i < n - 1:
                k = abs(self.turn(i)) / (0.5 * (s[i + 1] - s[i - 1]))
                lim = top / (1.0 + k * half)
            u = self.user_v
            if u is not None and u[i] < lim:
                lim = u[i]
            v[i] = lim
            self.cap[i] = lim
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
        c = self.cap[i] if self.cap[i] < self.cap[i + 1] else self.cap[i + 1]
        if c * c < a:
            a = c * c
        return math.sqrt(a) if a > 0.0 else 0.0


def _place(pts, x0, y0, th0):
    """Rotate by th0 and move to (x0, y0): pts are (x, y) pairs laid out from the origin heading along +x."""
    c = math.cos(th0)
    s = math.sin(th0)
    xs = []
    ys = []
    for x, y in pts:
        xs.append(x0 + c * x - s * y)
        ys.append(y0 + s * x + c * y)
    return xs, ys


def _steps(length, step):
    n = int(math.ceil(length / step))
    if n + 1 > MAX_POINTS:
        n = MAX_POINTS - 1
    return n if n >= 4 else 4


def circle(radius, x0=0.0, y0=0.0, th0=0.0, laps=1.0):
    """A circle through the start pose, tangent to its heading, turning left (radius < 0: right)."""
    if not 0.05 <= abs(radius) <= 50.0 or not 0.1 <= laps <= 10.0:
        raise ValueError("circle: the radius must be 0.05 to 50 m and laps 0.1 to 10")
    r = abs(radius)
    sign = 1.0 if radius > 0 else -1.0
    n = _steps(2.0 * math.pi * r * laps, STEP_M)
    pts = []
    for k in range(n + 1):
        a = 2.0 * math.pi * laps * k / n
        pts.append((r * math.sin(a), sign * r * (1.0 - math.cos(a))))
    return Path(*_place(pts, x0, y0, th0))


def lemniscate(a, x0=0.0, y0=0.0, th0=0.0):
    """Gerono's lemniscate x = a sin t, y = a sin t cos t (t: 0 .. 2 pi), turned so that it leaves the start pose
    along its heading: one lap of both lobes, back to the start."""
    if not 0.1 <= a <= 20.0:
        raise ValueError("lemniscate: the size a must be 0.1 to 20 m")
    n = _steps(3.06 * a * 2.0, STEP_M) if a < 1.0 else _steps(6.1 * a, STEP_M)
    rot = -math.pi / 4.0  # its tangent at t = 0 is at +45 degrees
    c = math.cos(rot)
    s = math.sin(rot)
    pts = []
    for k in range(n + 1):
        t = 2.0 * math.pi * k / n
        x = a * math.sin(t)
        y = a * math.sin(t) * math.cos(t)
        pts.append((c * x - s * y, s * x + c * y))
    return Path(*_place(pts, x0, y0, th0))


def zigzag_points(legs=4, leg_m=0.5, corner_deg=90.0, x0=0.0, y0=0.0, th0=0.0):
    """The corners of a zig-zag: `legs` straight legs of leg_m, turning by corner_deg alternately left and right,
    the first leg along the start heading. Returns (xs, ys) of legs + 1 points."""
    if not 1 <= legs <= 50 or not 0.05 <= leg_m <= 20.0 or not 10.0 <= corner_deg <= 170.0:
        raise ValueError("zig-zag: 1 to 50 legs of 0.05 to 20 m, corners of 10 to 170 degrees")
    turn = math.radians(corner_deg)
    pts = [(0.0, 0.0)]
    h = 0.0
    x = y = 0.0
    for k in range(legs):
        x += leg_m * math.cos(h)
        y += leg_m * math.sin(h)
        pts.append((x, y))
        h += turn if k % 2 == 0 else -turn
    return _place(pts, x0, y0, th0)


def rounded(xs, ys, radius, step=STEP_M):
    """The polyline with every corner replaced by an arc of `radius` tangent to both legs (each tangent point at
    most 45 % of the way along a leg): a path a wheel-speed-bounded robot can follow without stopping."""
    n = len(xs)
    if n < 3 or radius <= 0.0:
        return Path(xs, ys)
    ox = [xs[0]]
    oy = [ys[0]]
    for i in range(1, n - 1):
        ax, ay = xs[i] - xs[i - 1], ys[i] - ys[i - 1]
        bx, by = xs[i + 1] - xs[i], ys[i + 1] - ys[i]
        la = dist(ax, ay)
        lb = dist(bx, by)
        ax, ay, bx, by = ax / la, ay / la, bx / lb, by / lb
        turn = math.atan2(ax * by - ay * bx, ax * bx + ay * by)
        if abs(turn) < 1e-3:
            continue
        t = radius * math.tan(abs(turn) / 2.0)
        lim = 0.45 * (la if la < lb else lb)
        r = radius
        if t > lim:
            t = lim
            r = t / math.tan(abs(turn) / 2.0)
        sx, sy = xs[i] - ax * t, ys[i] - ay * t  # arc start on the incoming leg
        sign = 1.0 if turn > 0 else -1.0
        cx, cy = sx - sign * ay * r, sy + sign * ax * r  # centre, to the side the path turns to
        k = int(math.ceil(abs(turn) * r / step))
        if k < 2:
            k = 2
        a0 = math.atan2(sy - cy, sx - cx)
        for j in range(k + 1):
            a = a0 + sign * abs(turn) * j / k
            ox.append(cx + r * math.cos(a))
            oy.append(cy + r * math.sin(a))
    ox.append(xs[-1])
    oy.append(ys[-1])
    # drop points closer than 1 mm to the previous one (an arc that ends where the next begins)
    fx = [ox[0]]
    fy = [oy[0]]
    for i in range(1, len(ox)):
        if dist(ox[i] - fx[-1], oy[i] - fy[-1]) > 1e-3:
            fx.append(ox[i])
            fy.append(oy[i])
    return Path(fx, fy)
