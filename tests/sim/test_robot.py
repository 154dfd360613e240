# The whole robot in the simulator: both boards' firmware over the simulated UART. The master's link rules (boot
# while the slave runs, arming, ESTOP) and what it does when the slave fails safe, is lost, reboots, or the line
# corrupts bytes: the goal stops, the wheels stop, the master says why.
import math

from common import messages as M
from ddr.protocol import MASTER_MODES
from master import node as N
from sim.robot_sim import RobotSim


def ready(**kw):
    sim = RobotSim(**kw)
    sim.run(3.0, until=lambda s: s.node.mode == N.IDLE)
    assert sim.node.mode == N.IDLE, MASTER_MODES[sim.node.mode]
    return sim


def armed(**kw):
    sim = ready(**kw)
    assert sim.node.arm() == M.OK
    sim.run(1.0, until=lambda s: s.node.mode == N.ARMED)
    assert sim.node.mode == N.ARMED and sim.slave.node.mode == M.ARMED
    return sim


def moving(**kw):
    """Armed and 0.3 s into a point goal 2 m ahead."""
    sim = armed(**kw)
    assert sim.node.go(sim.node.planner.point(sim.node.pose(), 2.0, 0.0, None)) == M.OK
    sim.run(0.3)
    assert sim.node.mode == N.RUNNING and sim.slave.true_speeds(sim.slave.t_us)[0] > 10.0
    return sim


def wheels_stopped(sim):
    return all(abs(w) < 0.5 for w in sim.slave.true_speeds(sim.slave.t_us))


def test_the_master_finds_the_slave_reads_its_decode_mode_and_arms_it():
    sim = armed()
    assert sim.node.odometry.cpr == 390 * sim.slave.loop.wheels[0].decoder.mode
    assert sim.node.fault == N.F_NONE and sim.node.link.telemetry > 0


def test_a_master_that_boots_while_the_slave_is_armed_disarms_it_first():
    sim = RobotSim()
    sim.slave.node._enter(M.ARMED)  # a previous master armed it
    sim.run(3.0, until=lambda s: s.node.mode == N.IDLE)
    assert sim.node.mode == N.IDLE and sim.slave.node.mode == M.DISARMED


def test_commands_out_of_turn_are_refused():
    sim = ready()
    goal = sim.node.planner.point(sim.node.pose(), 1.0, 0.0, None)
    assert sim.node.go(goal) == M.BAD_STATE  # not armed
    assert sim.node.disarm() == M.BAD_STATE
    assert sim.node.clear() == M.BAD_STATE
    sim.run(0.5)
    assert sim.slave.node.mode == M.DISARMED and wheels_stopped(sim)


def test_a_point_is_reached_within_a_centimetre():
    sim = armed()
    sim.node.go(sim.node.planner.point(sim.node.pose(), 0.5, 0.5, math.pi / 2))
    sim.run(6.0, until=lambda s: s.node.goal is None)
    assert sim.node.mode == N.ARMED and sim.node.goals_done == 1
    sim.run(0.3)
    assert math.hypot(sim.x - 0.5, sim.y - 0.5) < 0.01
    assert abs(math.remainder(sim.theta - math.pi / 2, 2 * math.pi)) < 0.03
    assert wheels_stopped(sim)


def test_stop_ends_the_goal_and_the_wheels_stop():
    sim = moving()
    sim.node.stop()
    sim.run(0.5)
    assert sim.node.mode == N.ARMED and sim.node.goal is None and wheels_stopped(sim)


def test_a_slave_that_fails_safe_stops_the_goal_and_says_so():
    sim = moving()
    sim.slave.down.disconnect()  # the slave hears nothing: its watchdog stops it after 500 ms
    sim.run(1.0)
    assert sim.slave.node.mode == M.FAILSAFE
    assert sim.node.mode == N.FAULT and sim.node.fault == N.F_SLAVE_FAILSAFE and sim.node.goal is None
    assert wheels_stopped(sim)


def test_a_lost_slave_stops_the_goal_and_the_robot_stops_on_the_command_ttl():
    sim = moving()
    sim.slave.up.disconnect()  # no telemetry reaches the master
    sim.run(0.6)
    assert sim.node.mode == N.FAULT and sim.node.fault == N.F_SLAVE_LOST
    assert wheels_stopped(sim)  # the master stopped sending: the slave's stale command ramped to zero


def test_estop_latches_the_slave_and_clear_brings_it_back_disarmed():
    sim = moving()
    sim.node.estop()
    sim.run(0.5)
    assert sim.slave.node.mode == M.ESTOPPED and sim.node.mode == N.ESTOP and wheels_stopped(sim)
    assert sim.node.arm() == M.BAD_STATE
    assert sim.node.clear() == M.OK
    sim.run(1.0, until=lambda s: s.node.mode == N.IDLE)
    assert sim.node.mode == N.IDLE and sim.slave.node.mode == M.DISARMED


def test_a_slave_estopped_by_someone_else_is_not_released_by_a_booting_master():
    sim = RobotSim()
    sim.slave.node._enter(M.ESTOPPED)
    sim.run(1.5)
    assert sim.node.mode == N.ESTOP and sim.node.fault == N.F_SLAVE_ESTOP
    assert sim.slave.node.mode == M.ESTOPPED


def test_a_slave_reboot_mid_goal_is_a_fault_and_the_pose_does_not_jump():
    sim = moving()
    before = sim.node.pose()
    sim.slave.reset()
    sim.run(1.0)
    assert sim.node.mode == N.FAULT and sim.node.fault in (N.F_SLAVE_RESET, N.F_SLAVE_LOST, N.F_SLAVE_FAILSAFE)
    assert wheels_stopped(sim)
    x, y, _ = sim.node.pose()
    assert math.hypot(x - before[0], y - before[1]) < 0.3  # it coasted on, no jump to the counts' restart
    assert sim.node.clear() == M.OK
    sim.run(2.0, until=lambda s: s.node.mode == N.IDLE)
    assert sim.node.mode == N.IDLE


def test_corrupted_lines_never_crash_either_board_and_the_goal_completes_or_fails_safe():
    faults = {"flip": 0.002, "drop": 0.002, "garbage": 0.02, "dup_write": 0.02}
    sim = armed(uart_faults=faults, uart_faults_up=faults, seed=3)
    sim.node.go(sim.node.planner.point(sim.node.pose(), 1.0, 0.0, None))
    sim.run(6.0, until=lambda s: s.node.goal is None)
    assert sim.node.crashes == 0 and sim.slave.node.crashes == 0
    if sim.node.mode == N.ARMED:
        assert math.hypot(sim.x - 1.0, sim.y) < 0.02
    else:
        assert sim.node.mode == N.FAULT
        sim.run(0.5)
        assert wheels_stopped(sim)
    assert sim.node.link.parser.crc_err + sim.node.link.parser.cobs_err > 0  # the faults did reach the master


def test_the_master_commands_only_within_the_wheel_bound():
    sim = moving()
    top = 0.0
    for _ in range(50):
        sim.run(0.02)
        top = max(top, abs(sim.node._wheels[0]), abs(sim.node._wheels[1]))
    assert top <= sim.node.w_max + 1e-9


def test_odometry_follows_the_true_pose_and_a_radius_mismatch_shows_in_it():
    from master import paths

    for mismatch, low, high in ((0.0, 0.0, 0.01), (0.02, 0.05, 1.0)):
        sim = armed(geometry={"radius_mismatch": mismatch})
        node = sim.node
        node.go(node.planner.curve(node.pose(), paths.circle(0.5, laps=3.0), "circle"))
        sim.run(20.0, until=lambda s: s.node.goal is None)
        assert node.mode == N.ARMED, MASTER_MODES[node.mode]
        sim.run(0.3)
        x, y, _ = node.pose()
        err = math.hypot(x - sim.x, y - sim.y)
        assert low <= err < high, (mismatch, err)  # three laps: 9.4 m of counts integrated


def test_a_path_that_doubles_back_is_driven_to_its_end():
    sim = armed()
    node = sim.node
    node.go(node.planner.path(node.pose(), [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], None, "path", "round"))
    far = [0.0]
    sim.run(10.0, until=lambda s: s.node.goal is None, on_tick=lambda s: far.__setitem__(0, max(far[0], s.x)))
    assert node.mode == N.ARMED and node.goals_done == 1
    assert far[0] > 0.99 and math.hypot(sim.x, sim.y) < 0.01  # out to the hairpin, a turn in place, back


def test_goals_beyond_reach_are_refused_before_anything_moves():
    sim = armed()
    planner = sim.node.planner
    for bad in (lambda: planner.point(sim.node.pose(), float("inf"), 0.0, None),
                lambda: planner.point(sim.node.pose(), 1e30, 0.0, None),
                lambda: planner.point(sim.node.pose(), 1.0, 0.0, float("nan")),
                lambda: planner.path(sim.node.pose(), [0.0, 1e39], [0.0, 0.0], None, "path", "stop"),
                lambda: planner.path(sim.node.pose(), [0.0, 1.0, 1.0], [0.0, 0.0, 0.0], None, "path", "round"),
                lambda: planner.path(sim.node.pose(), [], [], None, "path", "stop")):
        try:
            bad()
        except ValueError:
            continue
        assert False, "accepted"
    assert sim.node.mode == N.ARMED and wheels_stopped(sim)


def test_a_blocked_robot_is_stopped_by_the_stall_watchdog():
    sim = armed(load=lambda t: (5000.0, 5000.0))  # a load no duty can overcome: the wheels cannot turn forward
    node = sim.node
    node.go(node.planner.point(node.pose(), 1.0, 0.0, None))
    sim.run(5.0)
    assert node.mode == N.FAULT and node.fault == N.F_STUCK and node.goal is None
    assert node._wheels == [0.0, 0.0]


def test_a_display_that_stops_answering_mid_goal_leaves_the_goal_running():
    sim = moving(oled=True)
    page = sim.node.oled
    sim.master.i2c.present = False  # a loose wire to the OLED while the robot drives
    sim.run(3.0)
    assert page.errors > 0 and sim.node.crashes == 0 and sim.node.fault == 0, (page.errors, sim.node.crashes)
    assert sim.node.mode in (N.RUNNING, N.ARMED), MASTER_MODES[sim.node.mode]  # still driving, or arrived
    sim.master.i2c.present = True
    sim.run(2.5)
    assert sim.master.i2c.picture() != bytes(1024) and sim.node.oled is page  # it came back
