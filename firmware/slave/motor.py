# H-bridge motor driver: signed duty to enable-PWM duty 0..1023 plus direction pin(s); off from construction.
#
# L298N wiring per docs/pins.md: EN carries the PWM, IN1 the direction and IN2 = NOT IN1 through an inverter, so one
# pin per motor gives forward/reverse/coast (a second direction pin may drive IN2 directly instead; the firmware
# never brakes, so the driver has no brake).
# Dead-zone compensation maps |duty| 1..1023 onto comp..1023, so that the controller's saturation limit stays the
# motor's real one (an additive offset would hide the last `comp` counts of saturation from the anti-windup).
try:
    from micropython import const
except ImportError:  # CPython: const is the identity
    def const(x):  # type: ignore[misc]
        return x

_MAX_DUTY = const(1023)


class Motor:
    def __init__(self, pwm, dir_pin, dir_pin_b, deadzone_comp, invert):
        """dir_pin_b: IN2's pin, or None (the inverter drives it); deadzone_comp: duty, 0 = off."""
        self._pwm = pwm
        self._dir = dir_pin
        self._dir_b = dir_pin_b
        pwm.duty(0)  # first: the motor is off before anything else happens
        dir_pin.value(0)
        if dir_pin_b is not None:
            dir_pin_b.value(1)
        self.deadzone_comp = deadzone_comp
        self.invert = invert
        self.duty = 0  # signed duty actually applied, -1023..1023

    def set_duty(self, duty):
        """duty: signed, -1023..1023 (clipped); returns the signed PWM duty applied."""
        d = int(duty)
        if d > _MAX_DUTY:
            d = _MAX_DUTY
        elif d < -_MAX_DUTY:
            d = -_MAX_DUTY
        mag = d if d >= 0 else -d
        comp = self.deadzone_comp
        if comp and mag:
            mag = comp + (mag * (_MAX_DUTY - comp)) // _MAX_DUTY
        forward = (d >= 0) != self.invert
        self._dir.value(1 if forward else 0)
        if self._dir_b is not None:
            self._dir_b.value(0 if forward else 1)
        self._pwm.duty(mag)
        self.duty = mag if d >= 0 else -mag
        return self.duty

    def coast(self):
        self._pwm.duty(0)
        self.duty = 0
