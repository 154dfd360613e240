# PI velocity controller with selectable anti-windup: none, clamping, and the dissertation's static AWC.
#
# v = kp*e + I is the unsaturated output, u = sat(v) what the motor driver gets (duty, -1023..1023).
#   none:   dI/dt = ki*e
#   clamp:  dI/dt = ki*e, except while saturated with e pushing further into saturation (conditional integration)
#   static: dI/dt = ki*e + awc_gain*(u - v), a static gain on the saturation excess fed back into the integrator
#           (back-calculation with awc_gain = 1/Tt; docs/anti-windup.md maps it to the dissertation's form).
# Whatever the mode, I stays within +-INTEGRAL_LIMIT times the duty limit, and a non-finite v or I (a NaN or an
# infinity from anywhere) sets `fault`, zeroes the state and outputs 0 until reset(): the wheel then coasts.
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]
        return x

AWC_NONE = const(0)
AWC_CLAMP = const(1)
AWC_STATIC = const(2)
# |I| <= INTEGRAL_LIMIT * the duty limit: four times the duty limit, so that even without anti-windup
# (awc none) the integrator cannot run away or lose its resolution in 30-bit floats
INTEGRAL_LIMIT = 4.0


def awc_from_name(name):
    # (comparisons, not a tuple of names: a tuple constant would sit in RAM)
    if name == "static":
        return AWC_STATIC
    if name == "clamp":
        return AWC_CLAMP
    if name == "none":
        return AWC_NONE
    raise ValueError("anti-windup must be none, clamp or static")


class PI:
    def __init__(self, kp, ki, awc=AWC_STATIC, awc_gain=0.0, out_min=-1023.0, out_max=1023.0):
        if out_min >= out_max:
            raise ValueError("PI output limits must satisfy min < max")
        self.kp = kp
        self.ki = ki
        self.awc = awc
        self.awc_gain = awc_gain  # 1/s
        self.out_min = out_min
        self.out_max = out_max
        self.i_max = INTEGRAL_LIMIT * (out_max if out_max > -out_min else -out_min)  # duty
        self.integral = 0.0  # duty
        self.output = 0.0  # u = sat(v), duty (v itself is not kept: kp * e + integral before the update)
        self.saturated = False
        self.fault = False  # a non-finite value was seen: output 0 until reset()
        self._error = 0.0

    def reset(self):
        self.integral = 0.0
        self.output = 0.0
        self.saturated = False
        self.fault = False
        self._error = 0.0

    def enable(self, output, error):
        """Bumpless start: seed the integrator so that the first output equals the duty already applied."""
        i = output - self.kp * error
        m = self.i_max  # within its bound, as in update()
        self.integral = m if i > m else (-m if i < -m else i)
        self._error = error

    def set_gains(self, kp, ki, awc_gain):
        """Change gains at run time without a step in the output (the P change is absorbed by the integrator)."""
        i = self.integral + (self.kp - kp) * self._error
        m = self.i_max
        self.integral = m if i > m else (-m if i < -m else i)
        self.kp = kp
        self.ki = ki
        self.awc_gain = awc_gain

    def update(self, setpoint, measured, dt):
        e = setpoint - measured
        i = self.integral
        v = self.kp * e + i
        if v - v != 0.0:  # NaN or infinity (both give NaN here; every finite v gives exactly 0)
            return self._fault()
        hi = self.out_max
        lo = self.out_min
        u = hi if v > hi else (lo if v < lo else v)
        awc = self.awc
        if awc == AWC_STATIC:
            g = self.awc_gain * dt
            if g > 1.0:  # a late tick: feed back at most the whole excess, never overcorrect past the limit
                g = 1.0
            i += self.ki * e * dt + g * (u - v)
        elif awc == AWC_CLAMP:
            if not ((v > hi and e > 0) or (v < lo and e < 0)):
                i += self.ki * e * dt
        else:
            i += self.ki * e * dt
        m = self.i_max
        if i > m:
            i = m
        elif i < -m:
            i = -m
        elif i != i:
            return self._fault()
        self.integral = i
        self._error = e
        self.output = u
        self.saturated = u != v
        return u

    def _fault(self):
        self.reset()
        self.fault = True
        return 0.0
