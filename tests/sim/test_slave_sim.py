# The slave firmware in the simulator: the closed loop reaches its setpoint, counts are exact at top speed in the
# default mode, and x4 loses counts there (the reason x1 is the default).
import numpy as np
import pytest

from sim.slave_sim import SlaveSim, Starved


def hold(speed_l, speed_r, seconds, **kw):
    sim = SlaveSim(**kw)
    trace = sim.run(seconds, lambda t: (speed_l, speed_r))
    return sim, trace


def test_closed_loop_reaches_its_setpoints_in_both_directions():
    sim, tr = hold(30.0, -20.0, 1.0)
    late = tr["t_s"] > 0.6
    assert abs(np.mean(tr["omega_true_l"][late]) - 30.0) < 0.3
    assert abs(np.mean(tr["omega_true_r"][late]) + 20.0) < 0.3
    assert sim.counts_lost() == [0, 0]
    assert sim.loop.overruns == 0


def test_the_firmware_drives_the_h_bridge_pins():
    sim, tr = hold(20.0, -20.0, 0.3)
    assert sim.bridges[0].signed_duty() > 0 > sim.bridges[1].signed_duty()
    assert tr["count_l"][-1] > 0 > tr["count_r"][-1]


def test_default_mode_loses_no_count_at_the_rated_top_speed():
    fast = {"order": 1, "K": 0.08, "tau_s": 0.1, "deadzone_duty": 82.0, "omega_max_rad_s": 75.0}
    sim, _ = hold(50.0, 48.5, 1.5, motors={"l": fast, "r": fast})
    assert sim.loop.wheels[0].decoder.mode == 1
    assert sim.counts_lost() == [0, 0]
    assert sim.irq.dropped == 0


def test_x4_at_top_speed_starves_the_main_loop():
    # 25,000 callbacks a second want more CPU than the board has: the control tick never runs again
    fast = {"order": 1, "K": 0.08, "tau_s": 0.1, "deadzone_duty": 82.0, "omega_max_rad_s": 75.0}
    with pytest.raises(Starved):
        hold(50.0, 48.5, 1.0, motors={"l": fast, "r": fast}, config={"decode": 4})


def test_without_the_direction_hint_late_reads_miscount_at_speed():
    sim, _ = hold(45.0, 45.0, 1.0, config={"direction_hint": False})
    assert sum(sim.counts_lost()) > 100


def test_runs_are_deterministic_for_a_seed():
    _, a = hold(25.0, 25.0, 0.3, seed=3)
    _, b = hold(25.0, 25.0, 0.3, seed=3)
    assert np.array_equal(a["omega_l"], b["omega_l"])


def test_the_ticks_wrap_during_a_run():
    sim, _ = hold(10.0, 10.0, 0.5, start_ticks_us=(1 << 30) - 200000)
    assert sim.clock.ticks_us() < 400000  # it wrapped
    assert sim.loop.overruns == 0 and sim.loop.ticks >= 49


def test_a_gc_pause_delays_the_tick_and_is_measured():
    sim, _ = hold(10.0, 10.0, 0.5, irq={"gc_interval_us": 100000.0, "gc_phase_us": 9500.0})
    assert sim.irq.gc_count >= 4
    assert sim.loop.jitter_max_us >= 500


def test_full_speed_reversals_keep_every_count():
    # the direction hint's hard case: the wheel passes through zero within a tick or two
    sim = SlaveSim()
    sim.run(2.4, lambda t: (45.0, -45.0) if int(t / 0.6) % 2 == 0 else (-45.0, 45.0))
    assert sim.counts_lost() == [0, 0]
    assert sim.irq.dropped == 0


def test_fast_motor_reversals_keep_every_count():
    fast = {"order": 1, "K": 0.08, "tau_s": 0.1, "deadzone_duty": 82.0, "omega_max_rad_s": 75.0}
    sim = SlaveSim(motors={"l": fast, "r": fast})
    sim.run(2.4, lambda t: (50.0, -50.0) if int(t / 0.6) % 2 == 0 else (-50.0, 50.0))
    assert sim.counts_lost() == [0, 0]
