# The board's CPU in the simulator: callbacks take it first, passes cost their calibrated board time, the slave
# holds its budget at the rated top speed at the pessimistic end, a slower board misses deadlines, a reset under
# master traffic comes back answering; and the cost table matches the firmware it was measured on (the slave's, the
# master's and the shared code), has every path the simulator charges either board for, and scales each by its kind.
import json

import pytest

from common import messages as M
from ddr import cpucal
from sim import budget
from sim.cpu import COSTS_FILE, board_costs
from sim.irq import IrqService
from sim.slave_sim import SlaveSim, Starved
from sim.uart import SimUart, UartLine
from slave import node as node_mod

RATED = node_mod.RATED_TOP_SPEED_CRAD_S / 100.0


def test_callbacks_take_the_cpu_before_the_main_loop():
    irq = IrqService({"service_us": 50.0, "read_delay_us": 0.0})
    irq.offer([100.0, 400.0], [0, 1])
    assert irq.main_finish(0.0, 300.0) == 350.0  # 100 us of work, 50 of callback, 200 more
    assert irq.main_finish(0.0, 500.0) == 600.0  # both callbacks inside
    assert irq.main_finish(120.0, 10.0) == 160.0  # starts while the first callback runs
    assert irq.main_work(0.0, 600.0) == 500.0
    assert irq.busy_us == 100.0


def test_gc_pauses_hold_the_main_loop_too():
    irq = IrqService({"service_us": 10.0, "gc_interval_us": 10000.0, "gc_phase_us": 1000.0, "gc_pause_us": 1000.0})
    assert irq.main_finish(500.0, 1000.0) == 2500.0
    assert irq.main_work(0.0, 10000.0) == 9000.0


def test_the_board_uart_waits_for_a_gap_when_asked_for_more_than_it_has():
    class Clock:
        now_us = 0.0

    rx, tx = UartLine(), UartLine()
    uart = SimUart(Clock, rx, tx)
    rx.send(bytes(range(1, 11)), 0.0)  # ten bytes, 86.8 us apart
    Clock.now_us = 200.0
    buf = bytearray(64)
    assert uart.readinto(buf) == 10  # the rest arrives while it waits
    assert uart.wait_us == pytest.approx(10 * 86.806 + 1000.0 - 200.0, abs=1.0)  # until 1 ms after the last
    assert uart.readinto(buf) is None  # nothing waiting: at once
    rx.send(b"\x01\x02", Clock.now_us)
    Clock.now_us = 5000.0
    one = bytearray(1)
    assert uart.readinto(one, 1) == 1 and uart.readinto(one, 1) == 1  # what the node does: never waits


def test_fast_forwarded_passes_agree_with_running_every_pass():
    a = budget.run(RATED, duration_s=0.5, settle_s=0.3, cpu="pessimistic")
    b = budget.run(RATED, duration_s=0.5, settle_s=0.3, cpu="pessimistic", exact_passes=True)
    for k in ("tick_overruns", "counts_lost", "slave_mode"):
        assert a[k] == b[k], k
    for k in ("telemetry_hz", "heartbeat_hz", "ticks_per_s"):  # the window's ends may split a tick differently
        assert abs(a[k] - b[k]) <= 2.5, k
    assert abs(a["cpu_load_percent"] - b["cpu_load_percent"]) < 1.0
    assert abs(a["tick_jitter_max_us"] - b["tick_jitter_max_us"]) < 600  # within one pass


@pytest.mark.parametrize("end", ["central", "pessimistic"])
def test_the_slave_holds_its_budget_at_the_rated_top_speed(end):
    r = budget.run(RATED, duration_s=2.0, cpu=end)
    assert r["slave_mode"] == "ARMED" and abs(r["speed_measured_rad_s"] - RATED) < 1.5
    assert r["tick_overruns"] == 0
    assert r["tick_jitter_max_us"] < 0.2 * r["tick_period_us"]
    assert r["counts_lost"] == 0 and r["irq_dropped"] == 0
    assert r["cpu_load_percent"] <= 85.0
    assert abs(r["telemetry_hz"] - 50.0) <= 1.0 and abs(r["heartbeat_hz"] - 5.0) <= 0.6


def test_a_slower_board_misses_its_deadlines():
    r = budget.run(RATED, duration_s=1.0, settle_s=0.5, cpu="pessimistic", cpu_factor=2.0)
    assert r["tick_overruns"] > 0 or r["tick_jitter_max_us"] >= 0.2 * r["tick_period_us"] or r["counts_lost"]


def test_x4_callbacks_starve_the_main_loop_and_the_simulator_says_so():
    with pytest.raises(Starved):
        SlaveSim(config={"decode": 4}).run(0.5, lambda t: (45.0, 45.0))


def test_commands_above_the_rated_top_speed_are_clamped():
    sim = SlaveSim(link=True)
    m = budget.Master(sim)
    m.send(M.SET_MODE, (M.ARMED, 0), ack=True)
    sim.step()
    for _ in range(3):
        m.send(M.SET_SPEED, (9000, -9000, 300))
        sim.step()
        sim.step()
    assert [w.setpoint for w in sim.loop.wheels] == [RATED, -RATED]


def test_a_reset_under_master_traffic_comes_back_disarmed_and_answering():
    sim = SlaveSim(link=True)
    m = budget.Master(sim)
    m.send(M.SET_MODE, (M.ARMED, 0), ack=True)
    next_speed = next_hb = 0.0
    reset_at, reset_done, back_at = 1.0e6, None, None
    while sim.t_us < 2.5e6:
        t = sim.t_us
        if t >= next_speed:
            m.send(M.SET_SPEED, (2000, 2000, 300))  # the master keeps talking at its full rate throughout
            next_speed += 20000.0
        if t >= next_hb:
            m.send(M.HEARTBEAT, (0, 1, 0, 0))
            next_hb += 200000.0
        if reset_done is None and t >= reset_at:
            assert sim.node.mode == M.ARMED and sim.loop.wheels[0].speed > 15.0
            sim.reset()
            reset_done = sim.t_us
            assert [b.signed_duty() for b in sim.bridges] == [0, 0]
            n_tlm = m.received.get(M.TELEMETRY, 0)
        if reset_done is not None and back_at is None and m.received.get(M.TELEMETRY, 0) > n_tlm:
            back_at = sim.t_us
            assert sim.node.mode == M.DISARMED
            m.send(M.SET_MODE, (M.ARMED, 0), ack=True)
        sim.step()
        m.pump()
    assert sim.resets == 1
    # back within 50 ms of the end of the boot (docs/cpu.md: 0.6 s from reset), DISARMED, and it takes commands
    assert back_at is not None and back_at - reset_done < 50000.0
    assert m.acks[-1][0] == M.SET_MODE and m.acks[-1][2] == M.OK
    assert sim.node.mode == M.ARMED and sim.loop.wheels[0].speed > 15.0


def test_the_cost_table_was_measured_on_this_firmware():
    with open(COSTS_FILE) as f:
        table = json.load(f)
    assert table["firmware_digest"] == cpucal.firmware_digest(), (
        "the firmware changed since sim/cpu_costs.json was measured: run `ddr bench --calibrate` on a quiet machine")
    central, pessimistic = board_costs("central"), board_costs("pessimistic")
    assert set(central) == set(pessimistic) and all(pessimistic[k] >= central[k] for k in central)


def test_the_table_has_every_master_path_the_simulator_charges():
    from master import follow
    from sim import master_sim

    ticks = {"master_tick_" + c for c in follow.FOLLOWERS}
    charged = ({"master_pass_idle", "master_tick_idle", "rx_byte", "tx_ACK", "master_oled_line", "master_oled_page",
                "master_oled_i2c"} | ticks | set(master_sim._RX_PATH.values()) | set(master_sim._TX_PATH.values()) |
               set(master_sim._HOST_PATHS))
    for end in ("central", "pessimistic"):
        costs = board_costs(end)
        assert charged <= set(costs), charged - set(costs)
        assert all(costs[k] > 0 for k in charged - {"master_tick_idle"}), {k: costs[k] for k in charged}
    assert ticks <= set(cpucal.FLOAT_PATHS)  # the position loop is float work: scaled by the float loops
    with open(COSTS_FILE) as f:
        detail = json.load(f)["detail_board_us"]["central"]
    assert {k.rsplit("_", 1)[0] for k in detail if k.startswith("master_tick_")} == ticks  # each on its drives


def test_the_calibration_scales_each_path_by_its_kind():
    ref = {"int_add": 0.03, "int_mul": 0.03, "int_div": 0.03, "float_add": 0.06, "float_mul": 0.06, "float_div": 0.06}
    t = cpucal.table({"ref_us": ref, "unix_us": {"tick": 1.0, "master_tick_kanayama": 1.0, "master_tick_idle": 1.0,
                                                 "master_rx_TELEMETRY": 1.0, "rx_GET_GAINS": -0.5},
                      "detail_us": {"master_tick_kanayama_curve": 1.0}})
    f = cpucal.factors(ref)
    for end in ("central", "pessimistic"):
        b = t["board_us"][end]
        assert b["tick"] == b["master_tick_kanayama"] == t["detail_board_us"][end]["master_tick_kanayama_curve"] == \
            round(f["float"][end], 1)
        assert b["master_tick_idle"] == b["master_rx_TELEMETRY"] == round(f["int"][end], 1)
        assert b["rx_GET_GAINS"] == 0.0 and b["store_save"] == cpucal.STORE_SAVE_US[end]


def test_the_digest_covers_the_master_firmware(tmp_path):
    import shutil

    shutil.copytree(cpucal.ROOT / "firmware", tmp_path / "firmware",
                    ignore=shutil.ignore_patterns("__pycache__", ".mypy_cache"))
    before = cpucal.firmware_digest(tmp_path)
    assert before == cpucal.firmware_digest()
    for part in ("master", "slave", "common"):
        f = sorted((tmp_path / "firmware" / part).glob("*.py"))[-1]
        text = f.read_text()
        f.write_text(text + "\n# changed\n")
        assert cpucal.firmware_digest(tmp_path) != before, part
        f.write_text(text)
    assert cpucal.firmware_digest(tmp_path) == before


def test_the_master_load_adds_up_at_the_link_rates():
    costs = board_costs("central")
    load = cpucal.master_load(costs, "pursuit", telemetry_bytes=40)
    assert load["total"] == pytest.approx(sum(v for k, v in load.items() if k != "total"))
    assert load["tick (pursuit), 50 Hz"] == pytest.approx(50 * costs["master_tick_pursuit"])
    assert load["rx TELEMETRY (40 bytes), 50 Hz"] == pytest.approx(
        50 * (40 * costs["rx_byte"] + costs["master_rx_TELEMETRY"]))
    assert "rx TELEMETRY (35 bytes), 50 Hz" in cpucal.master_load(costs)  # the protocol's length


def test_the_board_receives_in_bursts_as_its_rx_interrupt_moves_the_fifo():
    line = UartLine(fifo=16)
    line.send(bytes(range(1, 16)), 0.0)  # 15 bytes: under the FIFO threshold
    last = 15 * line.byte_us
    line.deliver(last + 1.0)
    assert line.waiting() == 0 and line.next_arrival() == pytest.approx(last + 2 * line.byte_us)
    line.deliver(last + 2 * line.byte_us + 0.01)  # the line idle for 2 byte times: the burst moves
    assert line.waiting() == 15
    line.take(15)
    line.send(bytes(range(1, 40)), 10000.0)  # 39 bytes back to back: 16, 16, then 7 after the line goes idle
    seen = []
    for k in range(1, 60):
        line.deliver(10000.0 + k * line.byte_us + 0.5)
        seen.append(line.waiting())
    assert sorted(set(seen)) == [0, 16, 32, 39]
