# The position controllers: what (v, w) the robot should drive now to follow a leg (drive along a path, or turn in place).
#
# Drive legs have one of four followers, selectable by name (reference/control.md section 4):
#   "p", "pd":  the dissertation's cascade: P (or PD) on the bearing error to a carrot point on the path, the
#               forward speed from the speed profile, gated by the bearing error;
#   "pursuit":  pure pursuit, curvature 2 y' / d^2 to a look-ahead point (look-ahead grows with speed);
#   "kanayama": Kanayama et al. 1990, tracking a reference that moves along the path at the profile speed.
# All share the along-track part: the profile speed at the robot's place on the path, and near a stopping end a P
# law on the distance left (which also backs the robot up if it went past). Reversing legs run the same law on the
# robot turned by pi. The node then scales (v, w) onto the wheel-speed bound keeping the curvature.
import math

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):  # type: ignore[misc]
        return x

from master.odometry import wrap

FOLLOWERS = ("p", "pd", "pursuit", "kanayama")
_SEARCH = const(4)  # segments searched ahead for the nearest point each tick: the robot moves at most 2.8 cm (1.4 segments) a tick, and each segment searched costs the board about 0.25 ms


class DriveLeg:
    """Follow `path` (a profiled paths.Path) from its first vertex to its last; stop there if `stop`."""

    def __init__(self, path, reverse, stop):
        self.path = path
        self.reverse = reverse
        self.stop = stop
        self.seg = 0  # segment of the nearest point
        self.s = 0.0  # arc length of the nearest point, m (beyond the end past the last vertex)
        self.s_ref = 0.0  # the moving reference (kanayama)
        self.cross = 0.0  # signed distance to the path (left +), m
        self.alpha_prev = 0.0
        self.v_ref = 0.0  # the reference's speed, m/s
        self.settled = 0

    def locate(self, x, y):
        """Update seg, s and cross for the robot at (x, y): the nearest point on the segments just ahead."""
        p = self.path
        px = p.x
        py = p.y
        best = 1e30
        i = self.seg
        last = p.n - 2
        end = i + _SEARCH if i + _SEARCH < last else last
        j = i
        while j <= end:
            dx = px[j + 1] - px[j]
            dy = py[j + 1] - py[j]
            span = p.s[j + 1] - p.s[j]
            a = ((x - px[j]) * dx + (y - py[j]) * dy) / (span * span)
            if a < 0.0 and j > 0:
                a = 0.0
            if a > 1.0 and j < last:
                a = 1.0
            qx = px[j] + a * dx - x
            qy = py[j] + a * dy - y
            d = qx * qx + qy * qy
            if d < best:
                best = d
                i = j
                self.s = p.s[j] + a * span
                self.cross = (dx * (y - py[j]) - dy * (x - px[j])) / span
            j += 1
        self.seg = i

    def point_at(self, s, out):
        """The path's point at arc length s (beyond either end: on the end segment's line) into out[0:2], its
        heading into out[2]; returns the segment index."""
        p = self.path
        i = self.seg
        last = p.n - 2
        while i < last and p.s[i + 1] < s:
            i += 1
        span = p.s[i + 1] - p.s[i]
        a = (s - p.s[i]) / span
        out[0] = p.x[i] + a * (p.x[i + 1] - p.x[i])
        out[1] = p.y[i] + a * (p.y[i + 1] - p.y[i])
        out[2] = math.atan2(p.y[i + 1] - p.y[i], p.x[i + 1] - p.x[i])
        return i


class TurnLeg:
    """Turn in place to `heading` (rad); done within `tol` rad (a turn that a drive leg follows hands over early:
    the drive's own steering takes out the rest)."""

    def __init__(self, heading, tol):
        self.heading = heading
        self.tol = tol
        self.settled = 0


class Follower:
    def __init__(self, cfg, geometry, w_max, accel):
        self.name = cfg["controller"]
        if self.name not in FOLLOWERS:
            raise ValueError("controller must be one of " + ", ".join(FOLLOWERS))
        self.cfg = cfg
        self.g = geometry
        self._pt = [0.0, 0.0, 0.0]
        # the limits from w_max (wheel-speed bound, rad/s) and accel (wheel acceleration budget, rad/s^2)
        g = geometry
        r = g.r_l if g.r_l < g.r_r else g.r_r
        self.v_top = r * w_max
        self.w_top = 2.0 * r * w_max / g.sep  # turning in place with both wheels at the bound
        self.a_lin = r * accel
        self.a_ang = 2.0 * r * accel / g.sep

    def turn(self, leg, theta, w_meas, out):
        """(v, w) for a turn leg; returns True once it is done."""
        e = wrap(leg.heading - theta)
        a = e if e >= 0.0 else -e
        w = math.sqrt(2.0 * self.a_ang * a)  # the fastest turn that can still stop at the heading
        lin = self.cfg["k_turn"] * a
        if lin < w:
            w = lin
        if w > self.w_top:
            w = self.w_top
        out[0] = 0.0
        out[1] = w if e >= 0.0 else -w
        if a < leg.tol and (leg.tol > 0.05 or -0.3 < w_meas < 0.3):
            leg.settled += 1
        else:
            leg.settled = 0
        return leg.settled >= 2 or (leg.tol > 0.05 and leg.settled >= 1)

    def drive(self, leg, x, y, theta, v_meas, dt, out):
        """(v, w) for a drive leg; returns True once it is done (at a stopping end: within tol_m and slow)."""
        cfg = self.cfg
        if leg.reverse:
            theta += math.pi
            v_meas = -v_meas
        leg.locate(x, y)
        p = leg.path
        # the along-track reference: s_ref runs along the profile (accelerating in time from the last tick's speed,
        # braking in space), never more than the look-ahead ahead of the robot; the robot's speed is the
        # reference's plus a P term on how far behind it is (so it stops where the reference stops: at the end)
        lead = cfg["lookahead_m"]
        j = leg.point_at(leg.s_ref, self._pt)
        vr = p.speed_at(j, leg.s_ref)
        up = leg.v_ref + self.a_lin * dt
        if vr > up:
            vr = up
        if leg.stop and vr < 0.02 and leg.s_ref < p.length:
            vr = 0.02  # the braking curve reaches zero speed only at the end: creep the last micrometres
        lag = cfg["lag_s"]
        ff = lag * (vr - leg.v_ref) / dt  # the wheel loop lags: lead it by its lag times the acceleration,
        top = lag * self.a_lin  # no more than the profile's own acceleration asks (a jump in the reference would
        if ff > top:  # otherwise turn into a spike, and a negative speed in the middle of a path)
            ff = top
        elif ff < -top:
            ff = -top
        leg.v_ref = vr
        leg.s_ref += vr * dt
        if leg.s_ref > leg.s + lead:
            leg.s_ref = leg.s + lead
        if leg.s_ref < leg.s < p.length:
            leg.s_ref = leg.s  # ahead of the reference mid-path (a corner cut short): it catches up, never pulls back
        if leg.stop and leg.s_ref > p.length:
            leg.s_ref = p.length
        v = vr + ff + cfg["k_along"] * (leg.s_ref - leg.s)
        left = p.length - leg.s
        if v < 0.0 and (not leg.stop or left > 0.02):
            v = 0.0  # backing up is for a stopping end the robot went past, never mid-path
        done = False
        if leg.stop:
            if -cfg["tol_m"] < left < cfg["tol_m"] and -0.02 < v_meas < 0.02 and leg.s_ref >= p.length:
                leg.settled += 1
                done = leg.settled >= 2
            else:
                leg.settled = 0
        elif left <= 0.0:
            done = True
        pt = self._pt
        c = math.cos(theta)
        sn = math.sin(theta)
        name = self.name
        if name == "kanayama":
            j = leg.point_at(leg.s_ref, pt)
            k = p.turn(j) / (0.5 * (p.s[j + 1] - p.s[j - 1])) if 0 < j < p.n - 1 else 0.0
            dx = pt[0] - x
            dy = pt[1] - y
            ex = c * dx + sn * dy
            ey = -sn * dx + c * dy
            eth = wrap(pt[2] - theta)
            v_out = vr * math.cos(eth) + cfg["kx"] * ex
            w = vr * k + vr * (cfg["ky"] * ey + cfg["kth"] * math.sin(eth))
            if vr < 0.05:  # at rest on the reference the Kanayama law cannot steer: hold the heading
                w += cfg["k_turn"] * 0.5 * eth
            v = v_out
        else:
            look = cfg["lookahead_m"] + cfg["lookahead_time_s"] * (v_meas if v_meas > 0.0 else 0.0)
            leg.point_at(leg.s + look, pt)
            dx = pt[0] - x
            dy = pt[1] - y
            xr = c * dx + sn * dy
            yr = -sn * dx + c * dy
            if name == "pursuit":
                d2 = xr * xr + yr * yr
                k = 2.0 * yr / d2 if d2 > 1e-6 else 0.0
                w = v * k
                if xr < 0.0 or v < 0.05:  # the point is behind (or the robot stops): turn towards it
                    w = cfg["k_turn"] * 0.5 * math.atan2(yr, xr)
            else:  # the dissertation's P / PD on the bearing to the carrot
                alpha = math.atan2(yr, xr)
                w = cfg["kp_heading"] * alpha
                if name == "pd":
                    w += cfg["kd_heading"] * (alpha - leg.alpha_prev) / dt
                leg.alpha_prev = alpha
            ca = xr / math.sqrt(xr * xr + yr * yr) if xr * xr + yr * yr > 1e-9 else 1.0
            if ca < 0.0:
                ca = 0.0
            v = v * ca  # gated by the heading error: no speed across the path
        if leg.reverse:
            v = -v
        out[0] = v
        out[1] = w
        return done
