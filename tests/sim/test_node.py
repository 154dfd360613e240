# The slave on the wire, in virtual time: modes, the command watchdog, ESTOP, sequencing, gains and config,
# and what a bad settings file does. (Invariants 7 to 9 of docs/protocol.md.)
import numpy as np

from common import messages as M
from sim.wired_host import SimHost
from slave import config
from slave.store import gains_to_e4

DEFAULT_E4 = gains_to_e4(config.DEFAULT_GAINS)  # the default gains as SET_GAINS carries them


def armed(**kw):
    h = SimHost(**kw)
    assert h.request(M.SET_MODE, (M.ARMED, 0)) == M.OK
    return h


def duties(h):
    return [w.motor.duty for w in h.node.loop.wheels]


def test_disarmed_at_start_and_set_speed_is_refused_until_armed():
    h = SimHost()
    assert h.node.mode == M.DISARMED
    assert h.request(M.SET_SPEED, (2000, 2000, 300)) == M.BAD_STATE
    h.run(0.3)
    assert duties(h) == [0, 0]


def test_speed_commands_drive_the_wheels():
    h = armed()
    h.run(0.6, every=0.1, each=lambda t: h.send(M.SET_SPEED, (2500, -1500, 300)))
    assert abs(h.sim.plants[0].omega - 25.0) < 1.5 and abs(h.sim.plants[1].omega + 15.0) < 1.5
    tlm = h.peer.latest[M.TELEMETRY].fields()
    assert abs(tlm["sp_l_crad_s"] - 2500) <= 1 and tlm["mode"] == M.ARMED


def test_a_stale_command_ramps_to_zero_and_never_resumes():
    h = armed(start_ticks_us=(1 << 30) - 200000)  # the ticks_us wrap falls inside the test
    h.send(M.SET_SPEED, (3000, 3000, 200))
    h.run(0.15, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))
    assert h.node.loop.wheels[0].setpoint == 30.0
    h.run(0.1, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))  # ttl 200 ms has passed
    assert h.node.loop.wheels[0].setpoint < 30.0
    assert h.node.status() & M.FLAG_STALE_COMMAND
    h.run(0.5, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))
    assert h.node.loop.wheels[0].setpoint == 0.0 and h.node.mode == M.ARMED  # heartbeats keep it armed
    assert abs(h.sim.plants[0].omega) < 1.0


def test_the_ttl_is_capped_at_300_ms():
    h = armed()
    h.send(M.SET_SPEED, (3000, 3000, 60000))
    h.run(0.29, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))
    assert h.node.loop.wheels[0].setpoint == 30.0
    h.run(0.03, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))
    assert h.node.loop.wheels[0].setpoint < 30.0


def test_silence_means_failsafe_with_motors_off_and_no_resume():
    h = armed()
    h.run(0.3, every=0.1, each=lambda t: h.send(M.SET_SPEED, (3000, 3000, 300)))
    h.run(0.55)
    assert h.node.mode == M.FAILSAFE and duties(h) == [0, 0]
    h.send(M.SET_SPEED, (3000, 3000, 300))  # the link is back: still no motion without re-arming
    h.run(0.2)
    assert h.node.mode == M.FAILSAFE and duties(h) == [0, 0]
    assert h.request(M.SET_MODE, (M.ARMED, 0)) == M.OK


def test_corrupt_and_unknown_frames_do_not_feed_the_watchdog():
    h = armed()
    good = h.peer.frame(M.SET_SPEED, (3000, 3000, 300))
    bad = bytearray(good)
    bad[5] ^= 0x40
    h.write(good)
    h.run(0.2, every=0.02, each=lambda t: h.write(bytes(bad)))
    h.run(0.15, every=0.02, each=lambda t: h.write(b"\x00\x05\x10\x7e\x01\x01\x01\x00"))
    assert h.node.loop.wheels[0].setpoint < 30.0  # the one good command went stale at 300 ms
    h.run(0.25, every=0.02, each=lambda t: h.write(bytes(bad)))
    assert h.node.mode == M.FAILSAFE
    assert h.node.parser.crc_err + h.node.parser.cobs_err + h.node.parser.bad_len > 20


def test_estop_latches_until_an_acknowledged_clear():
    h = armed()
    h.run(0.3, every=0.05, each=lambda t: h.send(M.SET_SPEED, (3000, 3000, 300)))
    h.send(M.ESTOP, (1,))
    h.step(2)
    assert h.node.mode == M.ESTOPPED and duties(h) == [0, 0]
    h.run(0.3, every=0.05, each=lambda t: h.send(M.SET_SPEED, (3000, 3000, 300)))
    assert duties(h) == [0, 0]
    assert h.request(M.SET_MODE, (M.ARMED, 0)) == M.BAD_STATE
    assert h.request(M.SET_MODE, (M.DISARMED, 0)) == M.BAD_STATE
    assert h.request(M.SET_MODE, (M.DISARMED, 1)) == M.OK
    assert h.node.mode == M.DISARMED


def test_estop_is_accepted_in_every_mode():
    for mode in (M.DISARMED, M.ARMED, M.BENCH):
        h = SimHost()
        h.request(M.SET_MODE, (mode, 0))
        h.send(M.ESTOP, (2,))
        h.step(2)
        assert h.node.mode == M.ESTOPPED, mode


def test_duplicates_apply_once_and_are_acknowledged_again():
    h = SimHost()
    frame_bytes = h.peer.frame(M.SET_GAINS, (0, 10000, 20000, 30000), ack=True)
    h.write(frame_bytes)
    h.step(2)
    h.node.gains_e4["l"] = [1, 2, 3]  # if the duplicate were applied, this would be overwritten
    h.write(frame_bytes)
    h.step(2)
    assert h.node.gains_e4["l"] == [1, 2, 3]
    assert len(h.acks(M.SET_GAINS)) == 2 and h.node.duplicates == 1


def test_sequence_gaps_are_counted():
    h = SimHost()
    for k in range(10):
        data = h.peer.frame(M.HEARTBEAT, (k, 0, 0, 0))
        if k not in (3, 4, 7):
            h.write(data)
        h.step(1)
    assert h.node.seq_gap == 3


def test_gains_are_bit_exact_and_survive_a_reboot(tmp_path):
    path = str(tmp_path / "slave.json")
    h = SimHost(store_path=path)
    assert h.request(M.SET_GAINS, (1, 123457, 3654321, 99)) == M.OK
    h.send(M.GET_GAINS, (1,))
    h.step(2)
    assert h.peer.latest[M.GAINS].values == (1, 123457, 3654321, 99)
    assert h.node.loop.wheels[1].pi.kp == 12.3457
    again = SimHost(store_path=path)
    assert again.node.gains_e4["r"] == [123457, 3654321, 99]
    assert not again.node.flags & M.FLAG_CONFIG_DEFAULTS


def test_bad_gains_and_bad_config_are_refused():
    h = SimHost()
    assert h.request(M.SET_GAINS, (3, 1, 1, 1)) == M.BAD_ARG
    assert h.request(M.SET_GAINS, (0, -1, 1, 1)) == M.BAD_ARG
    assert h.request(M.SET_CONFIG, (3, 0, 2, 100, 2, 300, 1023, 0)) == M.BAD_ARG  # decode 3
    assert h.request(M.SET_CONFIG, (1, 0, 2, 250, 2, 300, 1023, 0)) == M.BAD_ARG  # 250 Hz


def test_config_change_rebuilds_the_loop_and_its_interrupts(tmp_path):
    h = SimHost(store_path=str(tmp_path / "s.json"))
    assert h.request(M.SET_CONFIG, (2, 0, 2, 100, 1, 450, 1000, 40)) == M.OK
    h.send(M.GET_CONFIG, (0,))
    h.wait_for(M.CONFIG)
    assert h.peer.latest[M.CONFIG].values == (2, 0, 2, 100, 1, 450, 1000, 40)
    assert h.sim.enc_pins[0][0].trigger == 3 and h.sim.enc_pins[0][1].trigger == 0  # x2: both edges of A
    assert h.node.loop.period_us == 10000
    h.request(M.SET_MODE, (M.ARMED, 0))
    h.run(0.5, every=0.1, each=lambda t: h.send(M.SET_SPEED, (1000, 1000, 300)))
    assert abs(h.sim.plants[0].omega - 10.0) < 1.0
    assert h.sim.counts_lost() == [0, 0]


def test_a_corrupt_settings_file_means_defaults_and_a_flag(tmp_path):
    path = tmp_path / "slave.json"
    path.write_text('{"version": 1, "check": 1, "body": {"config": {}, "gains_e4": {"l": [1,2,3], "r": [1,2,3]}}}')
    h = SimHost(store_path=str(path))
    assert h.node.flags & M.FLAG_CONFIG_DEFAULTS
    assert h.node.gains_e4["l"] == DEFAULT_E4
    h.step(6)
    assert h.peer.latest[M.HEARTBEAT].values[2] & M.FLAG_CONFIG_DEFAULTS
    path.write_text("not json at all {")
    assert SimHost(store_path=str(path)).node.flags & M.FLAG_CONFIG_DEFAULTS


def test_bench_mode_obeys_set_duty_with_its_own_timeout():
    h = SimHost()
    h.request(M.SET_MODE, (M.BENCH, 0))
    h.send(M.SET_DUTY, (600, -300, 300))
    h.run(0.2, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))
    assert duties(h) == [600, -300]
    h.run(0.2, every=0.05, each=lambda t: h.send(M.HEARTBEAT, (0, 0, 0, 0)))
    assert duties(h) == [0, 0]


def test_telemetry_and_heartbeat_rates():
    h = SimHost()
    h.run(1.0)
    names = [m.name for m in h.peer.inbox]
    assert 45 <= names.count("TELEMETRY") <= 55
    assert 4 <= names.count("HEARTBEAT") <= 6  # 5 Hz: TELEMETRY carries mode and status at 50 Hz
    assert names.count("LINK_STATS") >= 1
    assert h.peer.stats()["crc_err"] == 0 and h.peer.seq_gap == 0
    assert np.isfinite(h.sim.t_us)


def test_errors_are_reported_and_rate_limited(tmp_path):
    path = tmp_path / "slave.json"
    path.write_text("garbage")
    h = SimHost(store_path=str(path))
    h.request(M.SET_MODE, (M.ARMED, 0))
    h.run(1.5)  # silence: failsafe
    errors = [m.values for m in h.peer.inbox if m.name == "ERROR"]
    assert errors[0][0] == 2  # running on defaults
    assert any(e[0] == 3 for e in errors)  # link lost
    assert h.peer.latest[M.HEARTBEAT].values[3] == 3
    times = [m.t_rx for m in h.peer.inbox if m.name == "ERROR"]
    assert all(b - a >= 0.49 for a, b in zip(times, times[1:]))


def test_a_duplicate_is_acknowledged_with_the_original_result():
    h = armed()
    data = h.peer.frame(M.SET_GAINS, (0, 1, 2, 3), ack=True)  # refused while ARMED
    h.write(data)
    h.step(2)
    h.write(data)
    h.step(2)
    assert [a.values[2] for a in h.acks(M.SET_GAINS)] == [M.BAD_STATE, M.BAD_STATE]


def test_an_older_speed_command_is_never_applied():
    h = armed()
    old = h.peer.frame(M.SET_SPEED, (3000, 3000, 300))
    stop = h.peer.frame(M.SET_SPEED, (0, 0, 300))
    h.write(stop)
    h.step(2)
    h.write(old)  # reordered (or replayed) after the stop
    h.step(5)
    assert h.node.loop.wheels[0].setpoint == 0.0 and h.node.stale_dropped == 1


def test_a_mode_change_without_ack_request_is_ignored():
    h = SimHost()
    h.send(M.SET_MODE, (M.ARMED, 0), ack=False)
    h.step(3)
    assert h.node.mode == M.DISARMED


def test_an_exception_in_the_loop_stops_the_motors_and_the_node_goes_on():
    h = armed()
    h.run(0.3, every=0.05, each=lambda t: h.send(M.SET_SPEED, (3000, 3000, 300)))
    assert duties(h)[0] > 0

    def boom():
        raise MemoryError("memory allocation failed")

    h.node.loop.poll = boom
    h.step(1)
    assert h.node.crashes == 1 and h.node.mode == M.FAILSAFE and duties(h) == [0, 0]
    h.step(3)
    assert duties(h) == [0, 0]


def test_settings_with_a_valid_checksum_but_wrong_types_mean_defaults(tmp_path):
    from slave.store import Store
    import os

    path = str(tmp_path / "slave.json")
    Store(os, path).save({"loop_hz": "fast"}, {"l": [1, 2, 3], "r": [1, 2, 3]})
    h = SimHost(store_path=path)
    assert h.node.flags & M.FLAG_CONFIG_DEFAULTS and h.node.loop.period_us == 10000


def test_gains_outside_the_safe_settings_are_refused_and_not_applied(tmp_path):
    path = str(tmp_path / "slave.json")
    h = SimHost(store_path=path)
    before = dict(h.node.gains_e4)
    for bad in ((2, 519000, 8650000, 10 ** 9 - 1),  # the awc 10^5 /s: awc_gain * dt far above 1
                (0, 550001, 0, 0),  # kp just above 55
                (1, 100000, 5800001, 0),  # ki just above 280 + 30 kp at kp 10
                (2, 0, 2800001, 0)):  # integral only, just above 280
        assert h.request(M.SET_GAINS, bad) == M.BAD_ARG, bad
    assert h.node.gains_e4 == before and h.node.loop.wheels[0].pi.awc_gain == config.DEFAULT_GAINS["awc_gain"]
    assert h.request(M.SET_GAINS, (2, 550000, 12500000, 1000000)) == M.OK  # the corner itself is safe
    assert SimHost(store_path=path).node.gains_e4["l"] == [550000, 12500000, 1000000]


def test_a_config_change_is_refused_when_the_gains_would_not_be_safe_with_it():
    h = SimHost()
    # the PLL at 100 Hz needs ki <= 650: gains above that, safe with the moving average, keep it refused
    assert h.request(M.SET_GAINS, (2, 519000, 8650000, 300000)) == M.OK
    assert h.request(M.SET_CONFIG, (1, 1, 2, 100, 2, 450, 1023, 0)) == M.BAD_ARG
    assert h.request(M.SET_CONFIG, (1, 0, 3, 100, 2, 450, 1023, 0)) == M.BAD_ARG  # a 3-tick average at 100 Hz
    assert h.request(M.SET_GAINS, (2, 300000, 5000000, 300000)) == M.OK
    assert h.request(M.SET_CONFIG, (1, 1, 2, 100, 2, 450, 1023, 0)) == M.OK
    assert h.request(M.SET_GAINS, (2, 519000, 8650000, 300000)) == M.BAD_ARG  # and now the PLL's bounds apply


def test_stored_gains_outside_the_safe_settings_mean_defaults(tmp_path):
    from slave.store import Store
    import os

    path = str(tmp_path / "slave.json")
    Store(os, path).save({}, {"l": [519000, 8650000, 10 ** 9], "r": [519000, 8650000, 300000]})
    h = SimHost(store_path=path)
    assert h.node.flags & M.FLAG_CONFIG_DEFAULTS
    assert h.node.loop.wheels[0].pi.awc_gain == config.DEFAULT_GAINS["awc_gain"]


def test_last_err_says_defaults_from_the_first_heartbeat(tmp_path):
    path = tmp_path / "slave.json"
    path.write_text("garbage")
    h = SimHost(store_path=str(path))
    assert h.node.last_err == 2
    h.run(0.2)
    beats = [m.values for m in h.peer.inbox if m.name == "HEARTBEAT"]
    assert beats and all(b[3] == 2 for b in beats)
    assert [m.values[0] for m in h.peer.inbox if m.name == "ERROR"] == [2]
    assert h.request(M.SET_GAINS, (2, 519000, 8650000, 300000)) == M.OK  # writes a valid file
    assert SimHost(store_path=str(path)).node.last_err == 0


def test_an_armed_wheel_at_zero_speed_parks_instead_of_humming():
    h = armed()
    h.run(0.5, every=0.02, each=lambda t: h.send(M.SET_SPEED, (2000, -2000, 300)))
    assert min(abs(d) for d in duties(h)) > 200
    seen = []

    def stop_and_watch(t):
        h.send(M.SET_SPEED, (0, 0, 300))
        seen.append(duties(h))

    h.run(1.5, every=0.02, each=stop_and_watch)
    assert all(w.parked for w in h.node.loop.wheels)
    assert all(d == [0, 0] for d in seen[-50:])  # the last second: motors off, not a hum
    assert all(abs(p.omega) < 0.5 for p in h.sim.plants)
    h.run(0.5, every=0.02, each=lambda t: h.send(M.SET_SPEED, (2000, -2000, 300)))  # resumes at once
    assert abs(h.sim.plants[0].omega - 20.0) < 1.5 and abs(h.sim.plants[1].omega + 20.0) < 1.5
