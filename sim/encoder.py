# Quadrature encoder: the A/B edges a wheel's angle produces, at the x4 resolution (1560 per revolution).
#
# Level n = floor(theta / step) counts quarter-cycles; its channel state (A<<1 | B) follows the Gray sequence
# 0, 2, 3, 1 (A leads B when turning forward). Crossing boundary b (between levels b-1 and b) changes A when b is
# odd, B when even; which edge it is depends on b mod 4 and the direction. Edge times are where the angle, linear
# between the plant's samples, crosses b*step.
import math

import numpy as np

LINES = 390  # per channel
GRAY = np.array([0, 2, 3, 1], dtype=np.int64)
A, B = 0, 1
RISING, FALLING = 1, 2

# b mod 4 of the boundaries that make each edge: (channel, edge) -> (forward residue, backward residue)
_RESIDUES = {(A, RISING): (1, 3), (A, FALLING): (3, 1), (B, RISING): (2, 0), (B, FALLING): (0, 2)}


def residues(triggers):
    """triggers: {channel: IRQ_RISING|IRQ_FALLING bits}. Returns (forward, backward) sets of b mod 4 that raise."""
    fwd, bwd = set(), set()
    for ch, trig in triggers.items():
        for edge in (RISING, FALLING):
            if trig & edge:
                f, b = _RESIDUES[(ch, edge)]
                fwd.add(f)
                bwd.add(b)
    return frozenset(fwd), frozenset(bwd)


def _boundaries(lo, hi, res):
    """Boundaries b with lo < b <= hi whose b mod 4 is in res, ascending."""
    if not res or hi <= lo:
        return _EMPTY_I
    if len(res) == 4:
        return np.arange(lo + 1, hi + 1, dtype=np.int64)
    rs = sorted(res)
    if len(rs) == 1 or (len(rs) == 2 and rs[1] - rs[0] == 2):
        step = 4 if len(rs) == 1 else 2
        first = lo + 1 + ((rs[0] - (lo + 1)) % step)
        return np.arange(first, hi + 1, step, dtype=np.int64)
    b = np.arange(lo + 1, hi + 1, dtype=np.int64)
    return b[np.isin(b & 3, rs)]


class Encoder:
    def __init__(self, lines=LINES, theta0=0.0):
        self.step = 2.0 * math.pi / (4 * lines)  # rad per edge
        self.level = int(math.floor(theta0 / self.step))
        self.fwd = frozenset()
        self.bwd = frozenset()

    def set_triggers(self, triggers):
        self.fwd, self.bwd = residues(triggers)

    def state(self):
        return int(GRAY[self.level % 4])

    def state_at(self, t_us, theta, when_us):
        """Channel states at the instants when_us, from the samples (t_us, theta)."""
        lv = np.floor(np.interp(when_us, t_us, theta) / self.step).astype(np.int64)
        return GRAY[lv & 3]

    def irq_edges(self, t_us, theta):
        """Edges that raise an IRQ between the samples, from where the last call ended: (times_us, boundaries,
        backward), backward True where the edge was crossed turning backwards."""
        d = np.diff(theta)
        if (d >= 0).all() or (d <= 0).all():
            runs = ((0, theta.size - 1),)
        else:
            s = np.sign(d)
            nz = np.nonzero(s)[0]
            cut = nz[1:][s[nz[1:]] != s[nz[:-1]]]
            bounds = [0] + cut.tolist() + [theta.size - 1]
            runs = tuple(zip(bounds[:-1], bounds[1:]))
        times, bounds_out, back = [], [], []
        step = self.step
        level = self.level
        for i, j in runs:
            end = int(math.floor(theta[j] / step))
            if end > level:
                b = _boundaries(level, end, self.fwd)
                tt = np.interp(b * step, theta[i:j + 1], t_us[i:j + 1])
                back.append(np.zeros(b.size, dtype=bool))
            elif end < level:
                b = _boundaries(end, level, self.bwd)[::-1]  # crossed downwards, latest-first reversed to time order
                tt = np.interp(b * step, theta[i:j + 1][::-1], t_us[i:j + 1][::-1])
                back.append(np.ones(b.size, dtype=bool))
            else:
                continue
            level = end
            times.append(tt)
            bounds_out.append(b)
        self.level = level
        if not times:
            return _EMPTY_F, _EMPTY_I, _EMPTY_B
        if len(times) == 1:
            return times[0], bounds_out[0], back[0]
        return np.concatenate(times), np.concatenate(bounds_out), np.concatenate(back)


_EMPTY_F = np.empty(0)
_EMPTY_I = np.empty(0, dtype=np.int64)
_EMPTY_B = np.empty(0, dtype=bool)
