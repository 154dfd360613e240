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
    """Wheel speed (rad/s) at each tick for the duties u, u[k] applied from tick k on (as telemetry logs it), from
    rest. window > 0 returns what the firmware's moving average over that many ticks reports instead: the angle
    turned over the last `window` ticks divided by their time."""
    b, a = linear_block(params, dt)
    y = signal.lfilter(b, a, deadzone(u, params["deadzone_duty"]))
    w = np.clip(y, -params["omega_max_rad_s"], params["omega_max_rad_s"])
    if window and window > 0:
        theta = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])  # angle at each tick (trapezoid)
        k = np.arange(w.size)
        n = np.minimum(k, window)
        w = np.where(n > 0, (theta - theta[k - n]) / (np.maximum(n, 1) * dt), 0.0)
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
