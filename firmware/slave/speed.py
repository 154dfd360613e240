# Wheel-speed estimation from encoder count deltas: the dissertation's moving average and a tracking loop (PLL).
#
# Both take the cumulative count and the measured tick length (ticks_diff, us) and return rad/s. They keep only
# small numbers (deltas, residuals), so they stay exact on the ESP8266's 30-bit floats however far the wheel turns.
from array import array


class MovingAverage:
    """Mean speed over the last `window` ticks: (counts now - counts n ticks ago) / (time over those ticks)."""

    def __init__(self, counts_per_rev, window):
        if window < 1:
            raise ValueError("moving-average window must be >= 1")
        self.window = window
        self._rad_per_count = 6.283185307179586 / counts_per_rev  # 2 pi
        self._deltas = array("i", [0] * window)  # counts per tick, ring buffer
        self._dts = array("i", [0] * window)  # us per tick, ring buffer
        self._i = 0
        self._sum_delta = 0
        self._sum_dt = 0
        self._last = None
        self.speed = 0.0  # rad/s

    def reset(self, count):
        for k in range(self.window):
            self._deltas[k] = 0
            self._dts[k] = 0
        self._sum_delta = 0
        self._sum_dt = 0
        self._last = count
        self.speed = 0.0

    def update(self, count, dt_us):
        if self._last is None:
            self.reset(count)
        delta = count - self._last
        self._last = count
        i = self._i
        self._sum_delta += delta - self._deltas[i]
        self._sum_dt += dt_us - self._dts[i]
        self._deltas[i] = delta
        self._dts[i] = dt_us
        self._i = (i + 1) % self.window
        if self._sum_dt > 0:
            self.speed = self._sum_delta * self._rad_per_count * 1e6 / self._sum_dt
        return self.speed


class TrackingLoop:
    """Type-2 phase-locked loop on the count (ODrive's form): kp = 2*bw, ki = bw^2, critically damped.

    No steady lag at constant speed and about a sixth of MA10's phase lag at the loop's crossover
    (reference: control.md section 3). Stable only while dt * kp < 1, so bw < loop_hz / 2.
    """

    def __init__(self, counts_per_rev, bandwidth):
        if bandwidth <= 0:
            raise ValueError("tracking-loop bandwidth must be > 0 rad/s")
        self.bandwidth = bandwidth
        self._kp = 2.0 * bandwidth
        self._ki = bandwidth * bandwidth
        self._rad_per_count = 6.283185307179586 / counts_per_rev  # 2 pi
        self._resid = 0.0  # estimated position minus the last count, counts
        self._vel = 0.0  # counts/s
        self._last = None
        self.speed = 0.0  # rad/s

    def reset(self, count):
        self._resid = 0.0
        self._vel = 0.0
        self._last = count
        self.speed = 0.0

    def update(self, count, dt_us):
        if self._last is None:
            self.reset(count)
        dt = dt_us * 1e-6
        delta = count - self._last
        self._last = count
        pred = self._resid + dt * self._vel  # predicted position, relative to the previous count
        err = delta - pred
        pos = pred + dt * self._kp * err
        self._vel += dt * self._ki * err
        if -0.5 * dt * self._ki < self._vel < 0.5 * dt * self._ki:
            self._vel = 0.0  # below one count per loop time constant: call it stopped
        self._resid = pos - delta
        self.speed = self._vel * self._rad_per_count
        return self.speed
