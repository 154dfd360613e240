# The slave's fixed-rate velocity loop: per wheel, counts -> speed estimate -> PI -> motor, with tick timing stats.
try:
    from micropython import const
except ImportError:  # CPython: const is the identity
    def const(x):  # type: ignore[misc]
        return x

# Parking (docs/anti-windup.md): at a zero setpoint, once the wheel has stood still (|speed| <= 1 rad/s, written
# inline in update(): x1 counts at 100 Hz over the 2-tick average are 0.8 rad/s a count) with a small duty for
# _PARK_HOLD_US, the loop coasts the motor and clears the integrator instead of humming in the dead-zone; a non-zero
# setpoint, or the wheel moving, resumes the loop from a clear integrator (as from rest).
_PARK_DUTY = const(150)  # |duty| at or below: not holding anything (the placeholder motor's dead-zone is 82)
_PARK_HOLD_US = const(150000)


class Wheel:
    """One wheel's loop. `sign` (+1 or -1) is the encoder's polarity against the motor's forward: set it so that a
    positive duty gives positive counts (the motor's own direction is Motor(invert=)); a wrong sign is positive
    feedback."""

    def __init__(self, decoder, estimator, pi, motor, sign, hint_on, hint_off, use_hint):
        self.decoder = decoder
        self.estimator = estimator
        self.pi = pi
        self.motor = motor
        self.sign = sign
        self.hint_on = hint_on  # rad/s: above this, callbacks count in the direction of travel
        self.hint_off = hint_off  # rad/s: below this, the channels decide again
        self.use_hint = use_hint
        self.setpoint = 0.0  # rad/s
        self.speed = 0.0  # rad/s, estimated
        self.enabled = True
        self.parked = False  # coasting at a zero setpoint, PI cleared (see _PARK_*)
        self._still_us = 0  # how long the wheel has stood still at a zero setpoint with a small duty
        self._rad_per_count = 6.283185307179586 / decoder.counts_per_rev  # 2 pi
        self._last = decoder.count
        self._fast_prev = 0.0

    def count(self):
        return self.sign * self.decoder.count

    def update(self, dt_us):
        decoder = self.decoder
        raw = decoder.count
        if self.use_hint and dt_us > 0:
            # The direction hint (inline: a call costs the board more than this). fast: rad/s over the last tick,
            # encoder sign. The hint goes on only where the channels were still read reliably, and off a tick
            # before the wheel can reach zero (a linear extrapolation over two ticks), so a reversal is always
            # decoded from the channels; docs/encoders.md has the rule for the thresholds. Only the tick sets it.
            fast = (raw - self._last) * self._rad_per_count * 1e6 / dt_us
            pred = 2.0 * fast - self._fast_prev
            self._fast_prev = fast
            hint = decoder.hint
            if hint == 0:
                if fast > self.hint_on and pred > self.hint_on:
                    decoder.hint = 1
                elif fast < -self.hint_on and pred < -self.hint_on:
                    decoder.hint = -1
            elif hint * fast < self.hint_off or hint * pred < self.hint_off:
                decoder.hint = 0
        self._last = raw
        speed = self.estimator.update(self.sign * raw, dt_us)
        self.speed = speed
        if not self.enabled:
            self.parked = False
            self._still_us = 0
            return
        pi = self.pi
        if pi.fault:  # a non-finite value: coast until the PI is reset (the node re-arms or stops)
            self.motor.coast()
            return
        setpoint = self.setpoint
        if setpoint == 0.0 and -1.0 <= speed <= 1.0:  # stopped
            if self.parked:
                return
            if -_PARK_DUTY <= pi.output <= _PARK_DUTY:
                self._still_us += dt_us
                if self._still_us >= _PARK_HOLD_US:
                    self.parked = True
                    pi.reset()
                    self.motor.coast()
                    return
            else:
                self._still_us = 0
        else:
            self.parked = False
            self._still_us = 0
        duty = pi.update(setpoint, speed, dt_us * 1e-6)
        if pi.fault:
            self.motor.coast()
            return
        self.motor.set_duty(duty)


class VelocityLoop:
    """Runs `tick()` every `period_us` from whatever calls `poll()`; counts overruns and the worst lateness."""

    def __init__(self, clock, wheels, period_us):
        if not 5000 <= period_us <= 10000:
            raise ValueError("loop rate must be 100 to 200 Hz")
        self.clock = clock
        self.wheels = wheels
        self.period_us = period_us
        self.ticks = 0
        self.overruns = 0  # ticks that started a whole period late (the schedule is then re-based)
        self.jitter_max_us = 0  # worst lateness of a tick against its schedule
        now = clock.ticks_us()
        self._next = clock.ticks_add(now, period_us)
        self._last = now

    def poll(self):
        """Run one tick if it is due; returns True when it ran. Call from the main loop as often as possible."""
        clock = self.clock
        now = clock.ticks_us()
        late = clock.ticks_diff(now, self._next)
        if late < 0:
            return False
        if late > self.jitter_max_us:
            self.jitter_max_us = late
        if late >= self.period_us:
            self.overruns += 1
            self._next = clock.ticks_add(now, self.period_us)
        else:
            self._next = clock.ticks_add(self._next, self.period_us)
        dt_us = clock.ticks_diff(now, self._last)
        self._last = now
        for wheel in self.wheels:
            wheel.update(dt_us)
        self.ticks += 1
        return True

    def next_due(self):
        return self._next

    def set_setpoints(self, left, right):
        self.wheels[0].setpoint = left
        self.wheels[1].setpoint = right
