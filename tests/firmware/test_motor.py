# Motor driver: off from construction, direction pins, clipping, dead-zone compensation, coast.
from sim.hal import GpioPort, HBridge, PwmBank, SimPin, SimPWM
from slave.motor import Motor


def rig(**kw):
    port = GpioPort()
    pwm = SimPWM(PwmBank(), SimPin(port, 13, SimPin.OUT, 0), freq=1000, duty=500)
    in1 = SimPin(port, 0, SimPin.OUT, 1)
    in2 = SimPin(port, 9, SimPin.OUT, 1) if kw.pop("two_pins", False) else None
    m = Motor(pwm, in1, in2, kw.get("deadzone_comp", 0), kw.get("invert", False))
    return m, pwm, in1, in2, HBridge(pwm, in1)


def test_off_from_construction():
    m, pwm, in1, _, bridge = rig()
    assert pwm.duty() == 0 and m.duty == 0 and bridge.signed_duty() == 0


def test_signed_duty_sets_direction_and_magnitude():
    m, pwm, in1, _, bridge = rig()
    assert m.set_duty(400.7) == 400
    assert bridge.signed_duty() == 400
    assert m.set_duty(-250) == -250
    assert bridge.signed_duty() == -250 and in1.value() == 0


def test_duty_is_clipped():
    m, pwm, _, _, bridge = rig()
    assert m.set_duty(5000) == 1023 and pwm.duty() == 1023
    assert m.set_duty(-5000) == -1023


def test_invert_swaps_the_direction_pin():
    m, _, in1, _, _ = rig(invert=True)
    m.set_duty(100)
    assert in1.value() == 0


def test_deadzone_compensation_keeps_full_scale():
    m, pwm, _, _, _ = rig(deadzone_comp=80)
    assert m.set_duty(0) == 0
    assert m.set_duty(1) == 80
    assert m.set_duty(1023) == 1023
    assert m.set_duty(-1023) == -1023
    assert m.set_duty(512) == 80 + (512 * 943) // 1023


def test_coast_and_the_second_direction_pin():
    m, pwm, in1, in2, _ = rig(two_pins=True)
    m.set_duty(300)
    assert in1.value() == 1 and in2.value() == 0 and pwm.duty() == 300
    m.set_duty(-300)
    assert in1.value() == 0 and in2.value() == 1
    m.coast()
    assert pwm.duty() == 0 and m.duty == 0
