# The Hammerstein-Wiener motor model as a fast discrete simulation over a whole log (system identification and
# tuning run it hundreds of times): duty clip and dead-zone, a zero-order-hold linear block, output clip.
import numpy as np
from scipy import signal

MAX_DUTY = 1023.0


def deadzone(u, d):
    u = np.clip(np.asarray(u, dtype=float), -MAX_DUTY, MAX_DUTY)
    return np.where(u > d, u - d, np.where(u < -d, u + d, 0.0))


def linear_block(params, dt):
    """(b, a) of the linear block discretised with a zero-order hold at dt, unit steady-state gain times K."""
    K = params["K"]
    if params["order"] == 1:
        a = np.exp(-dt / params["tau_s"])
        return np.array([0.0, K * (1.0 - a)]), np.array([1.0, -a])
    wn, z = params["wn"], params["zeta"]
    num, den = [K * wn * wn], [1.0, 2.0 * z * wn, wn * wn]
    b, a, _ = signal.cont2discrete((num, den), dt, method="zoh")
    return np.ravel(b), np.ravel(a)


def simulate(params, u, dt, window=0):
    """Wheel speed (rad/s) for the duty sequence u held for dt each, from rest. window > 0 adds the firmware's
    moving average over that many ticks, as the logged speed would show it."""
    b, a = linear_block(params, dt)
    y = signal.lfilter(b, a, deadzone(u, params["deadzone_duty"]))
    w = np.clip(y, -params["omega_max_rad_s"], params["omega_max_rad_s"])
    if window and window > 1:
        # the estimate at tick k is the mean speed over the last `window` ticks; the first ticks average what exists
        c = np.cumsum(np.concatenate([[0.0], w]))
        n = np.minimum(np.arange(1, w.size + 1), window)
        w = (c[1:] - c[np.arange(1, w.size + 1) - n]) / n
    return w


def static_speed(params, u):
    """Steady-state speed for constant duties u."""
    return np.clip(params["K"] * deadzone(u, params["deadzone_duty"]), -params["omega_max_rad_s"],
                   params["omega_max_rad_s"])


def fit_percent(y, y_hat):
    """MATLAB compare's fit: 100 * (1 - ||y - y_hat|| / ||y - mean(y)||)."""
    y = np.asarray(y, dtype=float)
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(y_hat)) / den))
