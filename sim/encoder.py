# Quadrature encoder: A/B edge times and channel states from the wheel angle, at the x4 resolution (1560/rev).
#
# Level n = floor(theta / step) counts quarter-cycles; its channel state (A<<1 | B) follows the Gray sequence
# 0, 2, 3, 1 (A leads B when turning forward). Edge times come from linear interpolation of the angle between
# the plant's sub-step samples (the speed hardly changes within a sub-step of a 0.1 s motor).
import math

import numpy as np

LINES = 390  # per channel
CPR_X4 = 4 * LINES  # 1560 edges per revolution on both channels
GRAY = np.array([0, 2, 3, 1], dtype=np.int64)


class Encoder:
    def __init__(self, lines=LINES, theta0=0.0):
        self.step = 2.0 * math.pi / (4 * lines)  # rad per edge
        self.level = int(math.floor(theta0 / self.step))

    def state(self):
        return int(GRAY[self.level % 4])

    def edges(self, t_us, theta):
        """Edges between the samples (t_us[k], theta[k]): (times_us, new_states, channel, direction), channel 0 for A
        and 1 for B, direction +1 forward. The first sample must be where the previous call ended."""
        lv = np.floor(theta / self.step).astype(np.int64)
        lv[0] = self.level  # floating-point safety: continue exactly from the last level
        d = np.diff(lv)
        idx = np.nonzero(d)[0]
        if idx.size == 0:
            return _EMPTY_F, _EMPTY_I, _EMPTY_I, _EMPTY_I
        m = np.abs(d[idx])
        j = np.repeat(idx, m)  # sub-step of each edge
        first = np.cumsum(m) - m
        i = np.arange(j.size) - np.repeat(first, m)  # 0, 1, ... within a sub-step
        sgn = np.sign(d[j])
        new = lv[j] + sgn * (i + 1)  # level after each edge
        boundary = np.where(sgn > 0, new, new + 1)  # level on the upper side of the crossed boundary
        th0 = theta[j]
        dth = theta[j + 1] - th0
        frac = (boundary * self.step - th0) / dth
        np.clip(frac, 0.0, 1.0, out=frac)
        times = t_us[j] + frac * (t_us[j + 1] - t_us[j])
        self.level = int(lv[-1])
        # boundaries 1 and 3 (mod 4) change A (0 -> 2, 3 -> 1); 0 and 2 change B
        channel = 1 - (boundary & 1)
        return times, GRAY[new & 3], channel, sgn


_EMPTY_F = np.empty(0)
_EMPTY_I = np.empty(0, dtype=np.int64)
