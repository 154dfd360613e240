# Hammerstein-Wiener motor plant per wheel: duty clip and dead-zone, first- or second-order linear block, speed clip.
#
# Conventions (BRIEF section 7, as MATLAB's idnlhw uses them): the input block clips duty to +-1023, then gives 0 for
# |u| <= d and u - d*sign(u) beyond; the linear block has steady-state gain K on that; the output block clips wheel
# speed to +-omega_max. Between control ticks the duty is constant, so the linear block is evaluated in closed form
# at any instants (first order: one exponential; second order: its modal form); the angle integrates the clipped
# speed between those samples (trapezoid; the speed is smooth on the 1 ms scale of the samples).
import math

import numpy as np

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


# Sane ranges of a motor model (low, high, unit), checked by the simulator here and by ddr.models for every model file
# (sysid's output, tune's and the simulator's input). A gear motor on this robot reaches at most the 327 rad/s that
# SET_SPEED's int16 crad/s carries (the simulator also draws every encoder edge: a 1e9 rad/s bound needed 24 GB);
# K is what full duty gives, so at most 1 rad/s per duty (1023 rad/s unclipped) and at least 1e-4 (0.1 rad/s: a
# motor that does not turn); tau from a 1 ms coreless motor to a 10 s flywheel; wn, zeta for order 2 likewise.
MODEL_LIMITS = {
    "K": (1e-4, 1.0, "rad/s per duty"),
    "tau_s": (1e-3, 10.0, "s"),
    "omega_max_rad_s": (0.1, 327.0, "rad/s"),
    "deadzone_duty": (0.0, 1022.0, "duty"),
    "zeta": (0.05, 10.0, ""),
    "wn": (0.1, 1000.0, "rad/s"),
}


def limits_error(params):
    """The first parameter of a motor model outside MODEL_LIMITS, as a phrase with its range and unit; None if sane.
    zeta and wn are checked for order 2 only (order 1 does not use them)."""
    keys = ("K", "tau_s", "omega_max_rad_s", "deadzone_duty") + (("zeta", "wn") if params.get("order") == 2 else ())
    for k in keys:
        if k not in params:
            continue
        low, high, unit = MODEL_LIMITS[k]
        v = params[k]
        if not low <= v <= high:  # (NaN fails this too)
            return "%s %g is outside %g to %g%s" % (k, v, low, high, " " + unit if unit else "")
    return None


def input_block(duty, deadzone):
    u = min(MAX_DUTY, max(-MAX_DUTY, duty))
    if u > deadzone:
        return u - deadzone
    if u < -deadzone:
        return u + deadzone
    return 0.0


class MotorPlant:
    """One wheel. `sample(u, t)` evaluates a constant-input segment at offsets t (s); `commit(t)` moves to offset t."""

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
        bad = limits_error({"order": self.order, "K": self.K, "tau_s": self.tau, "omega_max_rad_s": self.omega_max,
                            "deadzone_duty": self.deadzone, "zeta": self.zeta, "wn": self.wn})
        if bad:
            raise ValueError("motor model: " + bad)
        self.coupling = coupling  # fraction of the other wheel's dead-zoned duty that reaches this one
        self.noise = noise_rad_s  # process noise, rad/s (std) added to the linear state at every segment
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.state = np.zeros(2)  # linear block: speed (rad/s) and, for order 2, its derivative
        self.theta = 0.0  # wheel angle, rad
        if self.order == 2:
            z = self.zeta if abs(self.zeta - 1.0) > 1e-3 else 1.0 - 1e-3  # modal form needs distinct poles
            a = np.array([[0.0, 1.0], [-self.wn * self.wn, -2.0 * z * self.wn]])
            lam, vec = np.linalg.eig(a.astype(complex))
            self._lam = lam
            self._vec = vec
            self._vinv = np.linalg.inv(vec)
        self._seg = None

    @property
    def omega(self):
        return float(min(self.omega_max, max(-self.omega_max, self.state[0])))

    def _linear(self, x0, x_ss, t):
        """Second-order linear-block state at offsets t (s) from x0 under a constant input with equilibrium x_ss,
        (len(t), 2), by the modal form (the first order has its closed form inline in sample and commit)."""
        modal = self._vinv @ (x0 - x_ss)
        return x_ss + ((np.exp(np.outer(t, self._lam)) * modal) @ self._vec.T).real

    def sample(self, u_in, t):
        """u_in: linear-block input (dead-zoned duty, minus load, plus coupling) held from offset 0; t: increasing
        offsets (s, a list), t[0] = 0. Returns (omega, theta) lists at t: clipped speed (rad/s) and angle (rad).
        Commits nothing."""
        if self.noise:
            self.state[0] += self.noise * self.rng.standard_normal()
        x_ss = self.K * u_in
        wmax = self.omega_max
        th0 = self.theta
        if self.order == 1:
            # x(t) = x_ss + (x0 - x_ss) e^(-t/tau); unclipped, the angle is its exact integral
            d0 = float(self.state[0]) - x_ss
            k = -1.0 / self.tau
            decay = [math.exp(k * ti) for ti in t]
            x = [x_ss + d0 * e for e in decay]
            if -wmax <= min(x) and max(x) <= wmax:
                c = d0 * self.tau
                theta = [th0 + x_ss * ti + c * (1.0 - e) for ti, e in zip(t, decay)]
                self._seg = (x_ss, t, theta)
                return x, theta
        else:
            x = self._linear(self.state, np.array([x_ss, 0.0]), np.asarray(t))[:, 0].tolist()
        omega = [wmax if v > wmax else (-wmax if v < -wmax else v) for v in x]
        theta = [th0]
        for j in range(1, len(t)):
            theta.append(theta[-1] + 0.5 * (omega[j] + omega[j - 1]) * (t[j] - t[j - 1]))
        self._seg = (x_ss, t, theta)
        return omega, theta

    def commit(self, t_end):
        """End the sampled segment at offset t_end (s), which lies within it; returns the angle there."""
        x_ss, t, theta = self._seg
        if self.order == 1:
            self.state = np.array([x_ss + (float(self.state[0]) - x_ss) * math.exp(-t_end / self.tau), 0.0])
        else:
            self.state = self._linear(self.state, np.array([x_ss, 0.0]), np.array([t_end]))[0]
        # the angle as the encoder saw it: linear between samples, so edges and levels stay consistent
        j = 1
        while j < len(t) - 1 and t[j] < t_end:
            j += 1
        self.theta = theta[j - 1] + (theta[j] - theta[j - 1]) * (t_end - t[j - 1]) / (t[j] - t[j - 1])
        self._seg = None
        return self.theta


def first_order_step(K, tau, u, t):
    """Analytic response of the linear block from rest to a constant input: K*u*(1 - exp(-t/tau))."""
    return K * u * (1.0 - math.exp(-t / tau))
