# Quadrature encoder: the A/B edges a wheel's angle produces, at the x4 resolution (1560 per revolution).
#
# Level n = floor(theta / step) counts quarter-cycles; its channel state (A<<1 | B) follows the Gray sequence
# 0, 2, 3, 1 (A leads B when turning forward). Crossing boundary b (between levels b-1 and b) changes A when b is
# odd, B when even; which edge it is depends on b mod 4 and the direction. Edge times are where the angle, linear
# between the plant's samples, crosses b*step. Plain Python on short lists: a control period holds a few dozen
# edges, too few for numpy's per-call cost to pay off (docs/simulator.md has the profile).
import math

LINES = 390  # per channel
GRAY = (0, 2, 3, 1)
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


def boundaries(lo, hi, res):
    """Boundaries b with lo < b <= hi whose b mod 4 is in res, ascending."""
    if not res or hi <= lo:
        return range(0)
    if len(res) == 4:
        return range(lo + 1, hi + 1)
    rs = sorted(res)
    if len(rs) == 1 or (len(rs) == 2 and rs[1] - rs[0] == 2):
        step = 4 if len(rs) == 1 else 2
        return range(lo + 1 + ((rs[0] - (lo + 1)) % step), hi + 1, step)
    return [b for b in range(lo + 1, hi + 1) if (b & 3) in res]


class Encoder:
    def __init__(self, lines=LINES, theta0=0.0):
        self.step = 2.0 * math.pi / (4 * lines)  # rad per edge
        self.level = math.floor(theta0 / self.step)
        self.fwd = frozenset()
        self.bwd = frozenset()

    def set_triggers(self, triggers):
        self.fwd, self.bwd = residues(triggers)

    def state(self):
        return GRAY[self.level & 3]

    def states_at(self, t_us, theta, when_us):
        """Channel states at the increasing instants when_us, from the samples (t_us, theta) that span them."""
        out = []
        step = self.step
        j = 1
        last = len(t_us) - 1
        for r in when_us:
            while j < last and t_us[j] < r:
                j += 1
            t0 = t_us[j - 1]
            th0 = theta[j - 1]
            th = th0 + (theta[j] - th0) * (r - t0) / (t_us[j] - t0)
            out.append(GRAY[math.floor(th / step) & 3])
        return out

    def irq_edges(self, t_us, theta, level=None):
        """Edges that raise an IRQ between the samples, from `level` (default: where the last call ended):
        (times_us, boundaries, backward flags) as lists in time order, and the level at the last sample."""
        step = self.step
        level = self.level if level is None else level
        times, bounds, back = [], [], []
        fwd, bwd = self.fwd, self.bwd
        for j in range(1, len(theta)):
            th1 = theta[j]
            end = math.floor(th1 / step)
            if end == level:
                continue
            th0 = theta[j - 1]
            t0 = t_us[j - 1]
            rate = (t_us[j] - t0) / (th1 - th0)
            if end > level:
                for b in boundaries(level, end, fwd):
                    times.append(t0 + (b * step - th0) * rate)
                    bounds.append(b)
                    back.append(False)
            else:
                for b in reversed(boundaries(end, level, bwd)):
                    times.append(t0 + (b * step - th0) * rate)
                    bounds.append(b)
                    back.append(True)
            level = end
        return times, bounds, back, level
