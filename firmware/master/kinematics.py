# Differential-drive kinematics: wheel speeds <-> body speeds, and the wheel-speed bound applied without bending the path.
#
# v = (r_r w_r + r_l w_l) / 2, w = (r_r w_r - r_l w_l) / L; inverse w_r = (v + w L/2) / r_r, w_l = (v - w L/2) / r_l
# (m, rad, s; LaValle, Planning Algorithms 13.1.2). Each wheel has its own radius, so a measured mismatch can be
# configured. Results go into a caller's 2-slot list: the master's tick runs these 50 times a second and a tuple
# per call would be garbage on the board.


class Geometry:
    def __init__(self, radius_l_m, radius_r_m, separation_m):
        if not (0.0 < radius_l_m < 1.0 and 0.0 < radius_r_m < 1.0 and 0.0 < separation_m < 5.0):
            raise ValueError("geometry: wheel radii must lie in (0, 1) m and the separation in (0, 5) m")
        self.r_l = radius_l_m
        self.r_r = radius_r_m
        self.sep = separation_m

    def forward(self, w_l, w_r, out):
        """Wheel speeds (rad/s) -> out[0] = v (m/s), out[1] = w (rad/s)."""
        a = self.r_l * w_l
        b = self.r_r * w_r
        out[0] = 0.5 * (a + b)
        out[1] = (b - a) / self.sep

    def inverse(self, v, w, out):
        """Body speeds -> out[0] = left, out[1] = right wheel speed (rad/s)."""
        h = 0.5 * w * self.sep
        out[0] = (v - h) / self.r_l
        out[1] = (v + h) / self.r_r

    def wheel_command(self, v, w, w_max, out):
        """The wheel speeds for (v, w), both scaled by one factor if either would exceed w_max: the curvature w / v
        (the path) is kept and the robot only slows down. Returns the factor applied (1.0: within the bound)."""
        self.inverse(v, w, out)
        a = out[0] if out[0] >= 0.0 else -out[0]
        b = out[1] if out[1] >= 0.0 else -out[1]
        top = a if a > b else b
        if top <= w_max:
            return 1.0
        k = w_max / top
        if a >= b:  # the faster wheel exactly at the bound (the product could round one ulp above it)
            out[0] = w_max if out[0] > 0.0 else -w_max
            out[1] *= k
        else:
            out[0] *= k
            out[1] = w_max if out[1] > 0.0 else -w_max
        return k

    def top_speed(self, w_max):
        """The fastest straight-line speed (m/s): both wheels at w_max (the smaller wheel sets it)."""
        r = self.r_l if self.r_l < self.r_r else self.r_r
        return r * w_max
