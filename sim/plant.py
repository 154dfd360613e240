# Hammerstein-Wiener motor plant per wheel: duty clip and dead-zone, first- or second-order linear block, speed clip.
#
# Conventions (BRIEF section 7, as MATLAB's idnlhw uses them): the input block clips duty to +-1023, then gives 0 for
# |u| <= d and u - d*sign(u) beyond; the linear block has steady-state gain K on that; the output block clips wheel
# speed to +-omega_max. Between control ticks the duty is constant, so the linear block is advanced in closed form
# (exponential of the state matrix), sampled on a few sub-steps for the angle and the encoder edge times.
import math

import numpy as np
from scipy.linalg import expm

MAX_DUTY = 1023.0

# Documented placeholders until the motors are identified (docs/simulator.md): about 50 rad/s at full duty,
# tau about 0.1 s, dead-zone about 8 % duty.
DEFAULT_MOTOR = {
    "order": 1,
    "K": 0.055,  # rad/s per duty, on the dead-zoned duty
    "tau_s": 0.1,
    "zeta": 0.8,
    "wn": 20.0,
    "deadzone_duty": 82.0,
    "omega_max_rad_s": 50.0,
}


def input_block(duty, deadzone):
    u = min(MAX_DUTY, max(-MAX_DUTY, duty))
    if u > deadzone:
        return u - deadzone
    if u < -deadzone:
        return u + deadzone
    return 0.0


class MotorPlant:
    """One wheel. `advance(duty, h_us, n)` returns the clipped speed and the angle at n+1 equally spaced instants."""

    def __init__(self, params, coupling=0.0, noise_rad_s=0.0, rng=None):
        self.order = int(params["order"])
        if self.order not in (1, 2):
            raise ValueError("motor model order must be 1 or 2")
        self.K = float(params["K"])
        self.tau = float(params["tau_s"])
        self.zeta = float(params.get("zeta", DEFAULT_MOTOR["zeta"]))
        self.wn = float(params.get("wn", DEFAULT_MOTOR["wn"]))
        self.deadzone = float(params["deadzone_duty"])
        self.omega_max = float(params["omega_max_rad_s"])
        if self.K <= 0 or self.tau <= 0 or self.omega_max <= 0 or self.deadzone < 0:
            raise ValueError("motor model needs K, tau_s, omega_max_rad_s > 0 and deadzone_duty >= 0")
        self.coupling = coupling  # fraction of the other wheel's dead-zoned duty that reaches this one
        self.noise = noise_rad_s  # process noise, rad/s (std) added to the linear state every advance
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.state = np.zeros(2)  # linear block: speed (rad/s) and, for order 2, its derivative
        self.theta = 0.0  # wheel angle, rad
        self._cache = {}
        if self.order == 1:
            self._A = np.array([[-1.0 / self.tau, 0.0], [0.0, 0.0]])
        else:
            self._A = np.array([[0.0, 1.0], [-self.wn * self.wn, -2.0 * self.zeta * self.wn]])

    @property
    def omega(self):
        return float(min(self.omega_max, max(-self.omega_max, self.state[0])))

    def _powers(self, h_us, n):
        key = (h_us, n)
        p = self._cache.get(key)
        if p is None:
            phi = expm(self._A * (h_us * 1e-6))
            p = np.empty((n + 1, 2, 2))
            p[0] = np.eye(2)
            for k in range(1, n + 1):
                p[k] = p[k - 1] @ phi
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = p
        return p

    def advance(self, u_in, h_us, n):
        """u_in: linear-block input (dead-zoned duty, minus load, plus coupling), constant over n sub-steps of h_us."""
        x_ss = np.array([self.K * u_in, 0.0])
        if self.noise:
            self.state[0] += self.noise * self.rng.standard_normal()
        p = self._powers(h_us, n)
        xs = p @ (self.state - x_ss) + x_ss  # (n+1, 2)
        self.state = xs[-1].copy()
        omega = np.clip(xs[:, 0], -self.omega_max, self.omega_max)
        h = h_us * 1e-6
        theta = np.empty(n + 1)
        theta[0] = self.theta
        np.cumsum((omega[1:] + omega[:-1]) * (0.5 * h), out=theta[1:])
        theta[1:] += self.theta
        self.theta = float(theta[-1])
        return omega, theta


def first_order_step(K, tau, u, t):
    """Analytic response of the linear block from rest to a constant input: K*u*(1 - exp(-t/tau))."""
    return K * u * (1.0 - math.exp(-t / tau))
