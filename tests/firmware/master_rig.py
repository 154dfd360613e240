# Shared set-up for the master's firmware tests (CPython and the MicroPython unix port): a MasterNode for its wiring
# (settings, geometry, follower, planner, as the board builds them), and a purely kinematic robot that drives the
# commanded (v, w) exactly (no motors, no slave, no delay).
import math

from master import config, goal
from master.node import MasterNode
from sim.hal import SimClock

DT = 0.02  # s: the position loop at its default 50 Hz
# the robot here acts at once: nothing to predict (latency_s) and no wheel loop to lead (lag_s)
KINEMATIC = {"latency_s": 0.0, "lag_s": 0.0}


class NullUart:
    def readinto(self, buf, nbytes=None):
        return None

    def write(self, data, n=None):
        return len(data) if n is None else n


def node(**overrides):
    """A MasterNode on a silent UART: its cfg, geometry, follower and planner are what the tests drive."""
    for key in KINEMATIC:
        if key in config.defaults() and key not in overrides:
            overrides[key] = KINEMATIC[key]
    return MasterNode(NullUart(), SimClock(0), overrides)


class Robot:
    """A kinematic robot: each tick the command goes through Geometry.wheel_command (the wheel-speed bound, as the
    node applies it), and the pose moves along the exact arc of the resulting (v, w) for DT."""

    def __init__(self, n, x=0.0, y=0.0, theta=0.0):
        self.g = n.geometry
        self.w_max = n.w_max
        self.x = x
        self.y = y
        self.theta = theta
        self.v = 0.0  # m/s, as driven last tick
        self.w = 0.0  # rad/s
        self.top_wheel = 0.0  # the fastest wheel speed commanded, rad/s
        self._wheels = [0.0, 0.0]
        self._body = [0.0, 0.0]

    def pose(self):
        return self.x, self.y, self.theta

    def drive(self, v, w):
        wh = self._wheels
        self.g.wheel_command(v, w, self.w_max, wh)
        for s in wh:
            if abs(s) > self.top_wheel:
                self.top_wheel = abs(s)
        body = self._body
        self.g.forward(wh[0], wh[1], body)
        v, w = body[0], body[1]
        th = self.theta
        if -1e-9 < w < 1e-9:
            self.x += v * DT * math.cos(th)
            self.y += v * DT * math.sin(th)
        else:
            self.x += v / w * (math.sin(th + w * DT) - math.sin(th))
            self.y -= v / w * (math.cos(th + w * DT) - math.cos(th))
        self.theta = th + w * DT
        self.v = v
        self.w = w


def run_goal(n, g, robot, ticks, watch=None):
    """Step goal g with node n's follower on the robot until it is DONE; returns the ticks it took (None if it was
    still running). watch(leg), if given, is called every tick with the leg being driven."""
    f = n.follower
    out = [0.0, 0.0]
    for k in range(ticks):
        if g.step(f, robot.x, robot.y, robot.theta, robot.v, robot.w, DT, out) == goal.DONE:
            return k
        if watch is not None:
            watch(g.leg())
        robot.drive(out[0], out[1])
    return None
