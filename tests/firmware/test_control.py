# The velocity loop's schedule: ticks when due, counts overruns and lateness, survives the ticks_us wrap.
from sim.hal import SimClock
from slave.control import VelocityLoop


class CountingWheel:
    def __init__(self):
        self.dts = []
        self.setpoint = 0.0

    def update(self, dt_us):
        self.dts.append(dt_us)

    def stop(self):
        self.setpoint = 0.0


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


def test_setpoints_and_stop():
    clock, wheels, loop = rig()
    loop.set_setpoints(3.0, -2.0)
    assert wheels[0].setpoint == 3.0 and wheels[1].setpoint == -2.0
    loop.stop()
    assert wheels[0].setpoint == 0.0
