# Step-response and tracking metrics on a recorded velocity trace: overshoot, settling time, IAE, saturation.
import numpy as np


def overshoot_percent(t, y, target, t_step=0.0):
    """Peak beyond the target after the step, in the step's direction, in percent of the step size (0 if it never
    goes beyond). The step starts from y at t_step, so a step down (windup recovery) reports its undershoot."""
    m = t >= t_step
    if not m.any():
        return 0.0
    start = float(y[m][0])
    size = target - start
    if size == 0:
        return 0.0
    beyond = (y[m] - target) if size > 0 else (target - y[m])
    return max(0.0, float(beyond.max()) / abs(size) * 100.0)


def settling_s(t, y, target, t_step=0.0, band=0.02):
    """Time after the step from which y stays within +-band*|target| of the target; inf if it never settles."""
    m = t >= t_step
    tt, yy = t[m], y[m]
    if tt.size == 0:
        return float("inf")
    outside = np.abs(yy - target) > band * abs(target)
    if not outside.any():
        return 0.0
    last = int(np.nonzero(outside)[0][-1])
    if last == tt.size - 1:
        return float("inf")
    return float(tt[last + 1] - t_step)


def iae(t, y, setpoint):
    """Integral of |setpoint - y| over the record (rad with y in rad/s), by the rectangle rule on the ticks."""
    e = np.abs(np.asarray(setpoint) - y)
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0] if t.size > 1 else 0.0))
    return float((e * dt).sum())


def rms(x):
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def saturated_fraction(duty, limit=1023):
    duty = np.asarray(duty)
    if duty.size == 0:
        return 0.0
    return float((np.abs(duty) >= limit).mean())


def step_metrics(t, y, setpoint, target, t_step):
    return {
        "overshoot_percent": overshoot_percent(t, y, target, t_step),
        "settling_s": settling_s(t, y, target, t_step),
        "iae": iae(t, y, setpoint),
    }
