# Goals and their legs: a point (with or without a final heading), a list of points (stop at each or pass through),
# or a path, planned as the sequence of turns in place and drives the master runs one after the other.
#
# A point is reached the way the time-optimal bound says (reference/control.md section 5): turn in place towards
# it (or away from it, and reverse, when it lies behind: the shorter turn), then drive straight, then turn to the
# final heading if one is asked for. Paths are driven in one leg from their first vertex, after a turn onto their
# first heading if the robot does not face it. A polyline's corners are either stopped at and turned in place, or
# rounded by arcs of corner_radius and driven through; a hairpin (a turn of more than 150 degrees, which no arc of a
# useful radius fits) is always a stop. A leg that makes no progress for 3 s ends the goal (STUCK).
import math

from master import paths
from master.follow import DriveLeg, TurnLeg
from master.odometry import wrap

HANDOVER_RAD = 0.15  # a turn before a drive ends here: the drive's steering takes out the rest
FINAL_TOL_RAD = 0.01  # a final heading is held to this

# (Four limits are written where they are used, as literals: each module-level name costs the board RAM. No turn
# leg comes before a drive the robot already faces to within 0.03 rad; a corner sharper than 150 degrees (2.618 rad)
# is a hairpin; a leg that gains neither 5 mm nor 0.01 rad in 3 s is stuck; goals and vertices beyond 1000 m are
# refused: float32 holds 0.06 mm there.)

RUNNING = 0
DONE = 1
STUCK = 2


def _check_xy(x, y):
    if not (math.isfinite(x) and math.isfinite(y) and -1000.0 <= x <= 1000.0 and -1000.0 <= y <= 1000.0):
        raise ValueError("goal coordinates must be finite and within 1000 m")


class Goal:
    def __init__(self, kind, legs):
        if not legs:
            raise ValueError("a goal needs at least one leg")
        self.kind = kind
        self.legs = legs
        self.i = 0
        self._best = -1e30  # the leg's best progress so far (m along it, or minus the heading error)
        self._stall = 0.0  # s without progress

    def leg(self):
        """The leg being driven (None once all are done). Legs done and legs in all: self.i, len(self.legs)."""
        return self.legs[self.i] if self.i < len(self.legs) else None

    def step(self, follower, x, y, theta, v_meas, w_meas, dt, out):
        """(v, w) into out for this tick; returns RUNNING or DONE."""
        leg = self.leg()
        if leg is None:
            out[0] = 0.0
            out[1] = 0.0
            return DONE
        # act on where the robot will be when this command takes effect, not where the last telemetry saw it
        lead = follower.cfg["latency_s"]
        th = theta + w_meas * lead
        if isinstance(leg, TurnLeg):
            done = follower.turn(leg, th, w_meas, out)
        else:
            d = v_meas * lead
            done = follower.drive(leg, x + d * math.cos(theta), y + d * math.sin(theta), th, v_meas, dt, out)
        if done:
            self.i += 1
            self._best = -1e30
            self._stall = 0.0
            nxt = self.leg()
            if nxt is None:
                out[0] = 0.0
                out[1] = 0.0
                return DONE
            if isinstance(leg, TurnLeg) and isinstance(nxt, DriveLeg):
                return RUNNING  # this tick's turn command stands; the drive starts next tick
            return RUNNING
        # the stall watchdog: a leg that stops gaining ground (blocked wheels, a follower that lost its path)
        if isinstance(leg, TurnLeg):
            e = wrap(leg.heading - theta)
            gain = -(e if e >= 0.0 else -e)
            step = 0.01
        else:
            gain = leg.s
            step = 0.005
        if gain > self._best + step:
            self._best = gain
            self._stall = 0.0
        else:
            self._stall += dt
            if self._stall > 3.0:  # s
                out[0] = 0.0
                out[1] = 0.0
                return STUCK
        return RUNNING


class Planner:
    """Turns goal descriptions into Goals, with the robot's geometry and limits (profiles need them)."""

    def __init__(self, geometry, w_max, decel, corner_radius):
        self.g = geometry
        self.w_max = w_max
        self.accel_lin = min(geometry.r_l, geometry.r_r) * decel  # wheel rad/s^2 -> m/s^2: the profiles brake with it
        self.corner_radius = corner_radius

    def _drive(self, path, reverse, stop):
        path.profile(self.g, self.w_max, self.accel_lin, 1e9, 0.0 if stop else 1e9)
        return DriveLeg(path, reverse, stop)

    def _to_point(self, legs, x0, y0, th0, x, y, allow_reverse):
        """Legs from (x0, y0) heading th0 to (x, y); returns the heading the robot arrives with."""
        d = paths.dist(x - x0, y - y0)
        if d < 0.002:
            return th0
        bearing = math.atan2(y - y0, x - x0)
        reverse = allow_reverse and abs(wrap(bearing - th0)) > 0.5 * math.pi
        face = wrap(bearing + math.pi) if reverse else bearing
        if abs(wrap(face - th0)) > 0.03:  # aligned
            legs.append(TurnLeg(face, HANDOVER_RAD))
        legs.append(self._drive(paths.Path([x0, x], [y0, y], None), reverse, True))
        return face

    def point(self, pose, x, y, heading):
        _check_xy(x, y)
        if heading is not None and not math.isfinite(heading):
            raise ValueError("a final heading must be finite")
        legs = []  # type: list
        th = self._to_point(legs, pose[0], pose[1], pose[2], x, y, True)
        if heading is not None and (abs(wrap(heading - th)) > 0.5 * FINAL_TOL_RAD or not legs):
            legs.append(TurnLeg(wrap(heading), FINAL_TOL_RAD))
        if not legs:
            raise ValueError("the robot is already at that point")
        return Goal("point", legs)

    def points(self, pose, xs, ys, stop):
        """Through every point in order: stopping at each (turn, drive) or passing through (one rounded path)."""
        if len(xs) < 1 or len(xs) != len(ys):
            raise ValueError("a points goal needs at least one point")
        for x, y in zip(xs, ys):
            _check_xy(x, y)
        legs = []  # type: list
        if stop:
            x0, y0, th = pose
            for x, y in zip(xs, ys):
                th = self._to_point(legs, x0, y0, th, x, y, False)
                x0, y0 = x, y
            if not legs:
                raise ValueError("the robot is already at every point")
            return Goal("points", legs)
        px = [pose[0]]
        py = [pose[1]]
        for x, y in zip(xs, ys):  # a point where the last one already is adds nothing
            if paths.dist(x - px[-1], y - py[-1]) >= 1e-3:
                px.append(x)
                py.append(y)
        if len(px) < 2:
            raise ValueError("the robot is already at every point")
        return self.path(pose, px, py, None, "points", "round")

    def path(self, pose, xs, ys, speeds, kind, corners):
        """A polyline from xs, ys (its first vertex is where the robot starts it; speeds: per-vertex limits, m/s, or
        None). corners: "stop" to stop and turn at every corner sharper than 30 degrees, "round" to round the
        corners by corner_radius and drive through them (a polyline with speeds is driven through its vertices as
        given, at the curve bound each corner's angle allows). Hairpins (over 150 degrees) are stops either way."""
        n = len(xs)
        if n < 2 or n != len(ys) or (speeds is not None and len(speeds) != n):
            raise ValueError("a path needs at least 2 vertices, and one speed per vertex if any")
        for i in range(n):
            _check_xy(xs[i], ys[i])
            if i and paths.dist(xs[i] - xs[i - 1], ys[i] - ys[i - 1]) < 1e-4:
                raise ValueError("a path's consecutive vertices must be at least 0.1 mm apart")
        legs = []  # type: list
        x0, y0, th0 = pose
        if paths.dist(xs[0] - x0, ys[0] - y0) > 0.01:
            th0 = self._to_point(legs, x0, y0, th0, xs[0], ys[0], False)
        limit = 0.5236 if corners == "stop" else 2.618  # 30 or 150 degrees
        pieces = []
        start = 0
        for i in range(1, n - 1):
            a = wrap(math.atan2(ys[i + 1] - ys[i], xs[i + 1] - xs[i]) - math.atan2(ys[i] - ys[i - 1], xs[i] - xs[i - 1]))
            if abs(a) > limit:
                pieces.append((start, i + 1))
                start = i
        pieces.append((start, n))
        for a, b in pieces:
            px = xs[a:b]
            py = ys[a:b]
            if speeds is not None:
                p = paths.Path(px, py, speeds[a:b])
            elif corners == "round":
                p = paths.rounded(px, py, self.corner_radius)
            else:
                p = paths.Path(px, py, None)
            h = p.heading(0)
            if abs(wrap(h - th0)) > 0.03:  # aligned
                legs.append(TurnLeg(h, HANDOVER_RAD))
            legs.append(self._drive(p, False, True))
            th0 = p.heading(p.n - 2)
        return Goal(kind, legs)

    def curve(self, pose, path, kind):
        """A generated path (paths.circle, paths.lemniscate) laid out from the robot's pose."""
        legs = []  # type: list
        h = path.heading(0)
        if abs(wrap(h - pose[2])) > 0.03:  # aligned
            legs.append(TurnLeg(h, HANDOVER_RAD))
        legs.append(self._drive(path, False, True))
        return Goal(kind, legs)
