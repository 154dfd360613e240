# The position controllers on a purely kinematic robot (master_rig.Robot: the commanded (v, w), bounded as the node
# bounds it, integrated exactly, no motors and no delay): every follower from several starts onto a straight line
# and a circle, to a point at any bearing through the planner's legs, and the turn in place.
import math

import master_rig as R
from master import goal, paths
from master.follow import FOLLOWERS, DriveLeg, TurnLeg
from master.odometry import wrap

LINE_STARTS = ((0.0, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, -0.1, 1.0), (-0.1, 0.1, -0.8), (0.05, 0.0, 0.6))
CIRCLE_STARTS = ((0.0, 0.0, 0.0), (0.0, 0.05, 0.0), (0.02, -0.03, 0.2), (0.0, -0.1, -0.5))
# cross-track error once the robot has had half the path to settle, m: on a curve the P/PD carrot cascade lags
# (about 3 cm on a 0.5 m circle at the curve-bound speed); pure pursuit and Kanayama hold it to millimetres
CIRCLE_CROSS = {"p": 0.05, "pd": 0.05, "pursuit": 0.008, "kanayama": 0.008}
LINE_CROSS = 0.008


class Late:
    """The largest cross-track error of the drive leg over the second half of its path."""

    def __init__(self):
        self.worst = 0.0

    def __call__(self, leg):
        if isinstance(leg, DriveLeg) and leg.s > 0.5 * leg.path.length and abs(leg.cross) > self.worst:
            self.worst = abs(leg.cross)


def follow(name, path, start, ticks):
    n = R.node(controller=name)
    robot = R.Robot(n, *start)
    late = Late()
    k = R.run_goal(n, n.planner.curve(start, path, "test"), robot, ticks, late)
    return n, robot, k, late.worst


def test_every_follower_converges_onto_a_line_and_stops_at_its_end():
    for name in FOLLOWERS:
        for start in LINE_STARTS:
            n, robot, k, late = follow(name, paths.Path([0.0, 3.0], [0.0, 0.0], None), start, 2000)
            tol = n.cfg["tol_m"]
            assert k is not None, (name, start)  # done: within tol_m of the end and slow
            assert abs(robot.x - 3.0) <= tol and abs(robot.y) <= 0.003, (name, start, robot.x, robot.y)
            assert late <= LINE_CROSS, (name, start, late)
            assert abs(wrap(robot.theta)) < 0.05, (name, start, robot.theta)
            assert k * R.DT < 4.0  # 3 m at up to 1.4 m/s, with the turn onto the line
            assert robot.top_wheel <= n.w_max


def test_every_follower_converges_onto_a_circle():
    for name in FOLLOWERS:
        for start in CIRCLE_STARTS:
            n, robot, k, late = follow(name, paths.circle(0.5, laps=2.0), start, 3000)
            assert k is not None, (name, start)
            assert late <= CIRCLE_CROSS[name], (name, start, late)
            # back at the start, two laps later (the lag of the P/PD cascade shows here as well)
            assert math.sqrt(robot.x ** 2 + robot.y ** 2) <= CIRCLE_CROSS[name], (name, start, robot.x, robot.y)
            assert robot.top_wheel <= n.w_max


def test_every_follower_drives_the_planner_to_a_point_at_any_bearing():
    for name in FOLLOWERS:
        n = R.node(controller=name)
        for bearing in (0.0, 0.7, 1.6, 3.0, -2.2, -0.4):
            x, y = math.cos(bearing), math.sin(bearing)  # 1 m away
            robot = R.Robot(n)
            k = R.run_goal(n, n.planner.point((0.0, 0.0, 0.0), x, y, None), robot, 1000)
            assert k is not None, (name, bearing)
            err = math.sqrt((robot.x - x) ** 2 + (robot.y - y) ** 2)
            assert err < 0.01, (name, bearing, err)  # BRIEF section 8: final error < 1 cm


def test_a_final_heading_is_held_to_its_tolerance():
    n = R.node()
    for heading in (0.0, 1.5, -2.8, 3.1):
        robot = R.Robot(n, 0.0, 0.0, 0.3)
        k = R.run_goal(n, n.planner.point((0.0, 0.0, 0.3), 0.5, 0.2, heading), robot, 1000)
        assert k is not None, heading
        assert abs(wrap(robot.theta - heading)) <= goal.FINAL_TOL_RAD, (heading, robot.theta)
        assert math.sqrt((robot.x - 0.5) ** 2 + (robot.y - 0.2) ** 2) < 0.01


def test_turn_in_place_reaches_the_heading_from_every_side():
    n = R.node()
    f = n.follower
    out = [0.0, 0.0]
    for start, target in ((0.0, 1.0), (0.0, -1.0), (0.3, 3.0), (-3.0, 3.0), (2.5, -2.5), (0.0, math.pi), (1.0, 1.005)):
        for tol in (goal.FINAL_TOL_RAD, goal.HANDOVER_RAD):
            leg = TurnLeg(target, tol)
            robot = R.Robot(n, 0.0, 0.0, start)
            done = None
            for k in range(500):
                if f.turn(leg, robot.theta, robot.w, out):
                    done = k
                    break
                assert out[0] == 0.0 and abs(out[1]) <= f.w_top * (1.0 + 1e-12)
                robot.drive(out[0], out[1])
            assert done is not None, (start, target, tol)
            assert abs(wrap(robot.theta - target)) <= tol, (start, target, tol, robot.theta)
            assert abs(robot.x) < 1e-9 and abs(robot.y) < 1e-9  # in place
            # the shorter way round: never more than half a turn from where it started
            assert abs(robot.theta - start) <= math.pi + tol, (start, target, robot.theta)
