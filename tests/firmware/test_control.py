# The velocity loop's schedule: ticks when due, counts overruns and lateness, survives the ticks_us wrap; one wheel's
# loop: parking at a zero setpoint (docs/anti-windup.md) and coasting on a non-finite value.
from rig import decoder
from sim.hal import GpioPort, PwmBank, SimClock, SimPin, SimPWM
from slave.config import DEFAULT_GAINS
from slave.control import VelocityLoop, Wheel
from slave.motor import Motor
from slave.pi import AWC_STATIC, PI
from slave.speed import MovingAverage

TICK_US = 10000
PARK_DUTY = 150  # slave/control.py's _PARK_DUTY and _PARK_HOLD_US (const: no module attribute on the board)
HOLD_TICKS = 150000 // TICK_US


class CountingWheel:
    def __init__(self):
        self.dts = []
        self.setpoint = 0.0

    def update(self, dt_us):
        self.dts.append(dt_us)


def rig(start_ticks=0):
    clock = SimClock(start_ticks)
    wheels = [CountingWheel(), CountingWheel()]
    return clock, wheels, VelocityLoop(clock, wheels, 10000)


def test_ticks_only_when_due():
    clock, wheels, loop = rig()
    clock.advance_to(9999)
    assert not loop.poll()
    clock.advance_to(10000)
    assert loop.poll()
    assert not loop.poll()
    assert wheels[0].dts == [10000]


def test_lateness_is_measured_and_the_schedule_kept():
    clock, wheels, loop = rig()
    clock.advance_to(10300)
    loop.poll()
    clock.advance_to(20000)
    loop.poll()
    assert wheels[0].dts == [10300, 9700]
    assert loop.jitter_max_us == 300 and loop.overruns == 0


def test_a_whole_period_late_is_an_overrun_and_rebases():
    clock, wheels, loop = rig()
    clock.advance_to(25000)
    loop.poll()
    assert loop.overruns == 1
    clock.advance_to(30000)
    assert not loop.poll()
    clock.advance_to(35000)
    assert loop.poll()


def test_the_ticks_wrap_is_invisible():
    clock, wheels, loop = rig((1 << 30) - 25000)
    for k in range(1, 6):
        clock.advance_to(10000 * k)
        assert loop.poll()
    assert wheels[0].dts == [10000] * 5


def test_rate_outside_100_to_200_hz_is_refused():
    clock = SimClock()
    for period in (4999, 10001):
        try:
            VelocityLoop(clock, [], period)
        except ValueError:
            continue
        raise AssertionError("period %d accepted" % period)


def test_setpoints():
    clock, wheels, loop = rig()
    loop.set_setpoints(3.0, -2.0)
    assert wheels[0].setpoint == 3.0 and wheels[1].setpoint == -2.0


def wheel_rig(kp=DEFAULT_GAINS["kp"], ki=DEFAULT_GAINS["ki"]):
    dec, drv = decoder(1)
    port = GpioPort()
    motor = Motor(SimPWM(PwmBank(), SimPin(port, 13, SimPin.OUT, 0)), SimPin(port, 0, SimPin.OUT, 0), None, 0, False)
    pi = PI(kp, ki, AWC_STATIC, DEFAULT_GAINS["awc_gain"])
    w = Wheel(dec, MovingAverage(dec.counts_per_rev, 2), pi, motor, 1, 6.0, 4.0, False)
    return w, drv, motor


def ticks(w, n, drv=None, counts_per_tick=0):
    for _ in range(n):
        if counts_per_tick:
            drv.steps(4 * counts_per_tick)  # x1: one count per four quarter-cycles
        w.update(TICK_US)


def test_a_wheel_standing_still_at_zero_parks_after_the_hold():
    w, drv, motor = wheel_rig()
    w.pi.integral = 60.0  # what the integrator leaves in the dead-zone: the motor hums, the wheel does not turn
    ticks(w, HOLD_TICKS - 1)
    assert motor.duty == 60 and not w.parked
    ticks(w, 1)
    assert w.parked and motor.duty == 0 and w.pi.integral == 0.0
    ticks(w, 50)
    assert w.parked and motor.duty == 0


def test_a_parked_wheel_resumes_at_once_from_a_clear_integrator():
    w, drv, motor = wheel_rig()
    w.pi.integral = 60.0
    ticks(w, HOLD_TICKS + 5)
    w.setpoint = 10.0
    ticks(w, 1)
    fresh, _, _ = wheel_rig()
    fresh.setpoint = 10.0
    ticks(fresh, 1)
    # as from rest: kp * e, no stale integral
    assert not w.parked and motor.duty == fresh.motor.duty == int(DEFAULT_GAINS["kp"] * 10.0)


def test_a_wheel_holding_a_real_duty_is_not_parked():
    w, drv, motor = wheel_rig()
    w.pi.integral = PARK_DUTY + 50.0  # holding against a load (or stalled): not a hum, the loop keeps it
    ticks(w, 5 * HOLD_TICKS)
    assert not w.parked and motor.duty == PARK_DUTY + 50


def test_a_parked_wheel_that_starts_moving_is_controlled_again():
    w, drv, motor = wheel_rig()
    ticks(w, HOLD_TICKS + 1)
    assert w.parked
    ticks(w, 1, drv, 1)  # pushed: one count a tick is 1.6 rad/s; the 2-tick average sees 0.8 first
    assert w.parked
    ticks(w, 1, drv, 1)
    assert not w.parked and motor.duty < 0  # braking towards zero


def test_a_non_zero_setpoint_never_parks():
    w, drv, motor = wheel_rig(kp=0.0, ki=0.0)  # no drive at all, so the wheel stays still
    w.setpoint = 0.01
    ticks(w, 5 * HOLD_TICKS)
    assert not w.parked


def test_a_non_finite_value_coasts_the_wheel_until_the_pi_is_reset():
    w, drv, motor = wheel_rig()
    w.setpoint = 10.0
    ticks(w, 3)
    assert motor.duty > 0
    w.pi.integral = float("nan")
    ticks(w, 1)
    assert w.pi.fault and motor.duty == 0
    ticks(w, 20)
    assert motor.duty == 0  # latched: nothing drives the motor until someone resets the loop
    w.pi.reset()
    ticks(w, 1)
    assert motor.duty > 0


def test_a_disabled_wheel_neither_drives_nor_parks():
    w, drv, motor = wheel_rig()
    w.enabled = False
    w.setpoint = 10.0
    ticks(w, 3 * HOLD_TICKS)
    assert motor.duty == 0 and not w.parked
