# Odometry: the pose from the slave's wheel counts, integrated along exact arcs.
#
# The heading is a function of the two integer count totals alone (theta0 + (k_r C_r - k_l C_l) / L, with equal
# wheels k (C_r - C_l) / L), so its rounding does not accumulate however long the run (one float product's, about
# 2^-22 of the heading); x and y take one exact-arc step per telemetry frame (the chord of the arc
# the wheels drove, at the mean heading). Counts stay Python ints (small ints on the board up to 2**30: 2.7 million
# wheel turns at x1). x and y are kept as whole 10-um steps (ints: 10.7 km either way) plus a float remainder under
# one step, so the ESP8266's 30-bit floats (22 bits of mantissa) only ever carry one frame's increment: summed
# into a float, position would drift by about 2 cm per 100 m driven.
_Q = 100000.0  # position steps per metre
import math


class Odometry:
    def __init__(self, geometry, counts_per_rev):
        self.geometry = geometry
        self.set_counts_per_rev(counts_per_rev)
        self.x = 0.0  # m (read-only: _xq / _Q + _xr)
        self.y = 0.0  # m
        self._xq = 0  # whole steps of 1 / _Q m
        self._yq = 0
        self._xr = 0.0  # the rest, m
        self._yr = 0.0
        self.theta = 0.0  # rad, unwrapped (cos/sin take it as is)
        self._theta0 = 0.0
        self._c_l = 0  # counts since the pose was set
        self._c_r = 0
        self._last_l = None  # the slave's last totals (None: no telemetry yet)
        self._last_r = 0
        self.updates = 0
        self.jumps = 0  # telemetry whose count step was impossible (a slave reboot): skipped, not integrated
        self.max_step = 0  # counts: set from the wheel-speed bound by set_limit()

    def set_counts_per_rev(self, cpr):
        g = self.geometry
        self.cpr = cpr
        self._k_l = 2.0 * math.pi * g.r_l / cpr  # m per count
        self._k_r = 2.0 * math.pi * g.r_r / cpr

    def set_limit(self, w_max, frame_s):
        """Count steps beyond 4x what w_max allows between two frames, plus slack, are a slave that rebooted."""
        self.max_step = int(4.0 * w_max * frame_s * self.cpr / (2.0 * math.pi)) + 64

    def set_pose(self, x, y, theta):
        self._xq = int(x * _Q)
        self._yq = int(y * _Q)
        self._xr = x - self._xq / _Q
        self._yr = y - self._yq / _Q
        self.x = x
        self.y = y
        self._theta0 = theta
        self.theta = theta
        self._c_l = 0
        self._c_r = 0

    def resync(self):
        """The next frame's counts become the reference (after a slave reboot: its counts start again at 0)."""
        self._last_l = None

    def update(self, count_l, count_r):
        """One telemetry frame's count totals (signed: forward positive)."""
        if self._last_l is None:
            self._last_l = count_l
            self._last_r = count_r
            return
        d_l = count_l - self._last_l
        d_r = count_r - self._last_r
        self._last_l = count_l
        self._last_r = count_r
        m = self.max_step
        if m and (d_l > m or d_l < -m or d_r > m or d_r < -m):
            self.jumps += 1
            return
        self._c_l += d_l
        self._c_r += d_r
        k_l = self._k_l
        k_r = self._k_r
        old = self.theta
        if k_l == k_r:  # (equal wheels) the exact int difference times k: rounding of one product, not two
            new = self._theta0 + k_r * (self._c_r - self._c_l) / self.geometry.sep
        else:
            new = self._theta0 + (k_r * self._c_r - k_l * self._c_l) / self.geometry.sep
        ds = 0.5 * (k_l * d_l + k_r * d_r)
        h = 0.5 * (new - old)
        # chord of the arc: ds * sin(h) / h at the mean heading (exact for constant wheel speeds over the step)
        f = 1.0 - h * h / 6.0 if -1e-3 < h < 1e-3 else math.sin(h) / h
        mid = old + h
        r = self._xr + ds * f * math.cos(mid)
        q = int(r * _Q)  # whole steps move into the int: the float keeps less than one step
        self._xq += q
        self._xr = r - q / _Q
        self.x = self._xq / _Q + self._xr
        r = self._yr + ds * f * math.sin(mid)
        q = int(r * _Q)
        self._yq += q
        self._yr = r - q / _Q
        self.y = self._yq / _Q + self._yr
        self.theta = new
        self.updates += 1

    def heading(self):
        """theta wrapped to (-pi, pi]."""
        return wrap(self.theta)


def wrap(a):
    """An angle wrapped to (-pi, pi]."""
    two_pi = 2.0 * math.pi
    a = math.fmod(a, two_pi)
    if a > math.pi:
        a -= two_pi
    elif a <= -math.pi:
        a += two_pi
    return a
