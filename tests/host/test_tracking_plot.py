# The tracking comparison renders a PNG for one to three runs of a synthetic zig-zag trace.
import numpy as np
import pytest

from ddr import plot, tracking

R, L, W_MAX = 0.035, 0.2, 15.0
ZIGZAG = np.array([[0, 0], [0.5, 0], [0.5, 0.5], [1.0, 0.5], [1.0, 1.0]])


def zigzag_trace(gain, tau, dt=0.02, idle=10):
    """A turn-then-drive robot on the zig-zag: wheel setpoints, a first-order wheel lag tau (s), duty = gain * setpoint
    clipped to 1023, true and (slightly drifting) odometry poses, idle rows before the start and after arrival."""
    cols = {c: [] for c in ("t_s", "setpoint_l", "setpoint_r", "omega_true_l", "omega_true_r", "duty_l", "duty_r",
                            "x_m", "y_m", "theta_rad", "x_odom_m", "y_odom_m", "active")}
    x = y = th = 0.0
    wl = wr = 0.0
    k, target, t = 0, 1, 0.0
    for i in range(2000):
        active = idle <= i and target < len(ZIGZAG)
        sl = sr = 0.0
        if active:
            dx, dy = ZIGZAG[target] - (x, y)
            if np.hypot(dx, dy) < 0.01:
                target += 1
            else:
                err = float(tracking.wrap(np.arctan2(dy, dx) - th))
                v = 0.0 if abs(err) > 0.05 else R * W_MAX * 0.9
                w = np.clip(8 * err, -R * W_MAX / (L / 2), R * W_MAX / (L / 2))
                sl, sr = (v - w * L / 2) / R, (v + w * L / 2) / R
                scale = max(1.0, abs(sl) / W_MAX, abs(sr) / W_MAX)
                sl, sr = sl / scale, sr / scale
        elif i > idle and k == 0:
            k = i
        if k and i > k + idle:
            break
        wl += (sl - wl) * dt / tau
        wr += (sr - wr) * dt / tau
        for c, v in zip(cols, (t, sl, sr, wl, wr, np.clip(gain * sl, -1023, 1023), np.clip(gain * sr, -1023, 1023),
                               x, y, th, x * 1.01, y * 1.01, float(active))):
            cols[c].append(v)
        v, w = R * (wl + wr) / 2, R * (wr - wl) / L
        x, y, th = x + v * np.cos(th) * dt, y + v * np.sin(th) * dt, th + w * dt
        t += dt
    return {c: np.array(v) for c, v in cols.items()}


REFERENCE = {"kind": "path", "xy": ZIGZAG, "corners": [1, 2, 3], "goal": (1.0, 1.0), "start": (0.0, 0.0, 0.0)}
GEOMETRY = {"wheel_radius_m": R, "wheel_separation_m": L}


@pytest.mark.parametrize("n", [1, 3])
def test_tracking_comparison_writes_a_png(tmp_path, n):
    runs = []
    for label, gain, tau in (("none", 75.0, 0.12), ("clamp", 68.0, 0.08), ("static", 60.0, 0.05))[:n]:
        trace = zigzag_trace(gain, tau)
        runs.append((label, tracking.summary(trace, REFERENCE, GEOMETRY, W_MAX), trace, REFERENCE))
    assert runs[0][1]["saturated_fraction"] > 0  # the shading of saturated spans is drawn
    out = tmp_path / "tracking.png"
    plot.tracking_comparison(runs, out, "zig-zag, %d run%s" % (n, "s" if n > 1 else ""))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
