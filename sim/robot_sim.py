# The whole robot: both boards' firmware on their own simulated CPUs, the UART between them both ways, the motors,
# the encoders, and the true pose integrated from the true wheel angles along exact arcs.
#
# The two boards run conservatively interleaved: a board only runs ahead to where it cannot miss a byte the other
# may still send. The master sends only in its tick pass, so the slave may run up to the master's next tick; the
# master then runs up to where the slave is. Neither waits for the other beyond that, and no pass runs twice.
import math

from sim.master_sim import MasterSim
from sim.slave_sim import SlaveSim
from sim.trace import TELEMETRY_COLUMNS, TRUTH_COLUMNS, Trace

# True robot geometry: the placeholders the master is configured with (master/config.py), unless told otherwise.
GEOMETRY = {"wheel_radius_m": 0.035, "wheel_separation_m": 0.20, "radius_mismatch": 0.0}
POSE_COLUMNS = ("x_m", "y_m", "theta_rad", "x_odom_m", "y_odom_m", "theta_odom_rad", "active")
ROBOT_COLUMNS = TELEMETRY_COLUMNS + TRUTH_COLUMNS + POSE_COLUMNS


def true_geometry(geometry=None):
    """(r_l, r_r, L) of the simulated robot: radius_mismatch m makes the right wheel (1 + m/2) and the left
    (1 - m/2) times the nominal radius."""
    g = dict(GEOMETRY)
    for k in geometry or {}:
        if k not in GEOMETRY:
            raise ValueError("unknown robot geometry key " + k)
        g[k] = geometry[k]
    r = float(g["wheel_radius_m"])
    sep = float(g["wheel_separation_m"])
    m = float(g["radius_mismatch"])
    if not (0.005 <= r <= 0.5 and 0.02 <= sep <= 2.0 and -0.5 < m < 0.5):
        raise ValueError("robot geometry: wheel radius 0.005-0.5 m, separation 0.02-2 m, mismatch within +-0.5")
    return r * (1.0 - 0.5 * m), r * (1.0 + 0.5 * m), sep


class RobotSim:
    def __init__(self, slave_config=None, master_config=None, motors=None, geometry=None, seed=0, cpu="central",
                 cpu_factor=1.0, uart_faults=None, uart_faults_up=None, pose=(0.0, 0.0, 0.0), noise_rad_s=0.02,
                 load=None, coupling=0.0, store_path=None, listener=None, key=None, oled=False):
        self.r_l, self.r_r, self.sep = true_geometry(geometry)
        self.slave = SlaveSim(config=slave_config, motors=motors, seed=seed, link=True, uart_faults=uart_faults,
                              cpu=cpu, cpu_factor=cpu_factor, noise_rad_s=noise_rad_s, load=load, coupling=coupling,
                              store_path=store_path)
        if uart_faults_up:
            self.slave.up.faults.update(uart_faults_up)
        self.master = MasterSim(self.slave.up, self.slave.down, master_config, cpu=cpu, cpu_factor=cpu_factor,
                                listener=listener, key=key, oled=oled)
        self.x, self.y, self.theta = pose
        self.master.node.odometry.set_pose(*pose)
        self._phi = self.slave.wheel_angles(0.0)
        self._t_pose = 0.0
        self.t_us = 0.0

    @property
    def node(self):
        return self.master.node

    def _advance_pose(self, t):
        """Integrate the true pose to t along the arc the wheels drove since the last call."""
        phi = self.slave.wheel_angles(t)
        d_l = (phi[0] - self._phi[0]) * self.r_l
        d_r = (phi[1] - self._phi[1]) * self.r_r
        self._phi = phi
        ds = 0.5 * (d_l + d_r)
        dth = (d_r - d_l) / self.sep
        h = 0.5 * dth
        f = 1.0 - h * h / 6.0 if abs(h) < 1e-4 else math.sin(h) / h
        mid = self.theta + h
        self.x += ds * f * math.cos(mid)
        self.y += ds * f * math.sin(mid)
        self.theta += dth

    def run(self, duration_s, trace=None, until=None, on_tick=None):
        """Both boards for duration_s (or until until() is true, checked at each slave tick). One trace row per
        slave tick: the slave's telemetry, the true speeds and pose, the master's odometry. on_tick(sim) runs after
        each slave tick (tests and scenarios step commands there). Returns the trace."""
        trace = trace if trace is not None else Trace(ROBOT_COLUMNS)
        slave = self.slave
        master = self.master
        end = self.t_us + duration_s * 1e6
        while min(slave.t_us, master.t_us) < end:
            ts = slave.t_us
            tm = master.t_us
            h = max(tm, master.next_due_us())
            if ts < h:
                # the slave runs on towards the master's next sending instant, one pass at a time
                slave.horizon_us = h
                try:
                    ticked = slave._pass()
                finally:
                    slave.horizon_us = float("inf")
                if ticked:
                    t = slave.last_tick_us
                    self._advance_pose(t)
                    self._row(trace, t)
                    if on_tick is not None:
                        on_tick(self)
                    if until is not None and until(self):
                        break
            else:
                master.run_until(max(ts, tm + 1e-3), horizon_us=ts)
        self.t_us = max(self.t_us, min(slave.t_us, master.t_us))
        return trace

    def _row(self, trace, t):
        wl, wr = self.slave.loop.wheels
        true = self.slave.true_speeds(t)
        o = self.master.node.odometry
        active = 1.0 if self.master.node.goal is not None else 0.0
        trace.append((t * 1e-6, wl.setpoint, wr.setpoint, wl.speed, wr.speed, wl.motor.duty, wr.motor.duty,
                      wl.count(), wr.count(), true[0], true[1], self.x, self.y, self.theta, o.x, o.y, o.theta,
                      active))
