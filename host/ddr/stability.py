# The slave's safe settings, derived: a linear model of its discrete velocity loop and the check that the bounds in
# slave.config keep every admissible motor's closed loop stable and damped (docs/anti-windup.md, "Safe settings").
#
# Re-derive them for an identified motor by changing SAFE_PLANT (and the bounds in slave.config until
# bounds_violations() is empty again); tests/properties/test_gain_safety.py runs the check.
import math

import numpy as np

from slave import config as slave_config

RATES_HZ = (100, 125, 150, 175, 200)  # loop rates checked (slave.config takes any from 100 to 200)

# The motors the slave's safe-settings bounds (slave.config) are derived for, and the criterion they meet there:
# the placeholder motor's K and tau within a factor 1.5 either way, the duty applied 0 to half a tick after the
# counts are read, every closed-loop pole with a damping ratio of at least 0.1.
SAFE_PLANT = {"K": (0.055 / 1.5, 0.055 * 1.5), "tau_s": (0.1 / 1.5, 0.1 * 1.5)}
SAFE_DELAYS = (0.0, 0.25, 0.5)  # ticks between reading the counts and the new duty reaching the motor
SAFE_ZETA = 0.1


def loop_matrix(kp, ki, K, tau, loop_hz, estimator="ma", ma_window=2, pll_bandwidth=45.0, delay=0.0):
    """The velocity loop, linearised (no saturation, dead-zone or count quantisation), as x[k+1] = A x[k] from one
    tick to the next at setpoint 0. State: wheel speed, the angle turned in each of the last n ticks (the moving
    average's window; one for the PLL), the PLL's residual and speed, the integral, the duty applied last tick.
    Each tick, as slave.control and slave.pi do it: the estimate from the angles, then u = kp*e + I and
    I += ki*e*dt; the motor keeps the old duty for `delay` ticks (the tick's computation), then takes u, and the
    first-order motor K/(tau s + 1) integrates exactly under that piecewise-constant duty."""
    dt = 1.0 / loop_hz
    n = ma_window if estimator == "ma" else 1
    iw, i_d, ires, ivel = 0, 1, 1 + n, 2 + n
    ii = 1 + n + (2 if estimator == "pll" else 0)
    iu = ii + 1
    size = iu + 1

    def hold(h):
        """Speed and angle after h seconds under a constant duty: (speed from speed, from duty), (angle ...)."""
        if h <= 0:
            return (1.0, 0.0), (0.0, 0.0)
        a = math.exp(-h / tau)
        return (a, K * (1.0 - a)), (tau * (1.0 - a), K * (h - tau * (1.0 - a)))

    (wa1, wb1), (ta1, tb1) = hold(delay * dt)
    (wa2, wb2), (ta2, tb2) = hold((1.0 - delay) * dt)
    A = np.zeros((size, size))
    for j in range(size):
        x = np.zeros(size)
        x[j] = 1.0
        y = np.zeros(size)
        if estimator == "ma":
            speed = x[i_d:i_d + n].sum() / (n * dt)
        else:  # slave.speed.TrackingLoop, in radians
            pred = x[ires] + dt * x[ivel]
            err = x[i_d] - pred
            y[ires] = pred + dt * 2.0 * pll_bandwidth * err - x[i_d]
            y[ivel] = x[ivel] + dt * pll_bandwidth * pll_bandwidth * err
            speed = y[ivel]
        e = -speed
        u = kp * e + x[ii]
        y[ii] = x[ii] + ki * dt * e if ki else 0.0  # ki = 0: the integral is a constant, not a mode
        w = x[iw]
        angle = ta1 * w + tb1 * x[iu]
        w = wa1 * w + wb1 * x[iu]
        angle += ta2 * w + tb2 * u
        y[iw] = wa2 * w + wb2 * u
        y[i_d] = angle
        y[i_d + 1:i_d + n] = x[i_d:i_d + n - 1]
        y[iu] = u
        A[:, j] = y
    return A


def damping(A, loop_hz):
    """(spectral radius, smallest damping ratio of any oscillating pole: 1.0 when none oscillates)."""
    poles = np.linalg.eigvals(A)
    zeta = 1.0
    for z in poles:
        if abs(z.imag) > 1e-9 or z.real < 0:
            s = np.log(complex(z)) * loop_hz
            zeta = min(zeta, -s.real / abs(s))
    return float(np.max(np.abs(poles))), zeta


def worst_damping(kp, ki, loop_hz, estimator="ma", ma_window=2, pll_bandwidth=45.0, plants=3):
    """The smallest damping ratio over the admissible motors (a plants x plants grid of K and tau, log-spaced) and
    delays; negative when some of them is unstable."""
    worst = 1.0
    for K in np.geomspace(*SAFE_PLANT["K"], plants):
        for tau in np.geomspace(*SAFE_PLANT["tau_s"], plants):
            for d in SAFE_DELAYS:
                r, z = damping(loop_matrix(kp, ki, K, tau, loop_hz, estimator, ma_window, pll_bandwidth, d),
                               loop_hz)
                worst = min(worst, z if r < 1.0 else -1.0)
    return worst


def plant_in_safe_range(model):
    """Whether a motor model lies in the range the slave's safe-settings bounds were derived for."""
    return bool(model["order"] == 1 and SAFE_PLANT["K"][0] <= model["K"] <= SAFE_PLANT["K"][1]
                and SAFE_PLANT["tau_s"][0] <= model["tau_s"] <= SAFE_PLANT["tau_s"][1])


def admitted_estimators():
    """Every (loop_hz, estimator, ma_window, pll_bandwidth) slave.config takes at RATES_HZ, the PLL at the ends of
    its band and in the middle (zero gains, so that only the estimator settings are judged)."""
    zero = {"kp": 0.0, "ki": 0.0, "awc_gain": 0.0}
    out = []
    for hz in RATES_HZ:
        lo = slave_config.PLL_BW_MIN * hz
        for est, params in (("ma", [(n, 45.0) for n in range(1, 51)]),
                            ("pll", [(2, bw) for bw in (lo, 0.5 * (lo + 0.5 * hz), 0.499 * hz)])):
            for window, bw in params:
                try:
                    slave_config.merged({"loop_hz": hz, "estimator": est, "ma_window": window, "pll_bandwidth": bw,
                                         "gains_l": zero, "gains_r": zero})
                except ValueError:
                    continue
                out.append((hz, est, window, bw))
    return out


def bound_mesh(estimator, n_kp=12, n_ki=6):
    """(kp, ki) points filling slave.config's bounds for `estimator`, edges included."""
    ki_max, ki_0, ki_per_kp = slave_config.KI_BOUNDS[estimator]
    pts = []
    for kp in np.linspace(0.0, slave_config.KP_MAX, n_kp):
        top = min(ki_max, ki_0 + ki_per_kp * kp)
        pts.extend((float(kp), float(ki)) for ki in np.linspace(0.0, top, n_ki))
    return pts


def bounds_violations(plants=3, n_kp=12, n_ki=6):
    """The (estimator, kp, ki, loop_hz, ma_window, pll_bandwidth, worst zeta) inside slave.config's bounds where some
    admissible motor's loop is damped less than SAFE_ZETA (or unstable): empty when the bounds are safe."""
    bad = []
    settings = admitted_estimators()
    for est in ("ma", "pll"):
        for kp, ki in bound_mesh(est, n_kp, n_ki):
            for hz, e, window, bw in settings:
                if e != est:
                    continue
                z = worst_damping(kp, ki, hz, est, window, bw, plants)
                if z < SAFE_ZETA:
                    bad.append((est, kp, ki, hz, window, bw, z))
    return bad
