# `ddr sim run point|points|circle|lemniscate|zigzag|path`: the whole robot in the simulator following a goal, and
# its trace turned into the result JSON (ddr.tracking has the metrics, docs/tracking.md their definitions).
import math
import os
import tempfile

import numpy as np

from ddr import tracking
from ddr.errors import DdrError
from ddr.protocol import MASTER_FAULTS, MASTER_MODES

SCENARIOS = ("point", "points", "circle", "lemniscate", "zigzag", "path")
CONTROLLERS = ("p", "pd", "pursuit", "kanayama")
# Defaults: a point 1 m ahead; a 1 m square of points; a circle of 0.5 m; a lemniscate of Gerono with a = 0.3 m, where
# a wheel saturates about 10 % of the time at the profile the wheel bound allows (docs/tracking.md); a zig-zag of 4
# legs of 0.5 m with 90-degree corners (reference/control.md's benchmark B11).
DEFAULT_POINT = (1.0, 0.0)
SQUARE = ((1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))
CIRCLE_R = 0.5
LEMNISCATE_A = 0.3
ZIGZAG = {"legs": 4, "leg_m": 0.5, "corner_deg": 90.0}
BOOT_S = 3.0  # the master is given this long to find the slave and arm it
MAX_RUN_S = 120.0  # simulated seconds a goal may take at its lower bound (the simulator runs at ~20x here)
# The motors the slave's default gains are safe on (firmware/slave/config.py: K and tau within 1.5x of the
# placeholder); outside it the gains must come from `ddr tune` for that model.
K_RANGE = (0.037, 0.083)
TAU_RANGE = (0.067, 0.15)


class Setup:
    """What a run is: the goal to plan and the reference the metrics measure against."""

    def __init__(self, scenario, goal=None, waypoints=None, speeds=None, corner_deg=None, through=False,
                 radius=None, size=None):
        self.scenario = scenario
        self.goal = goal
        self.waypoints = waypoints
        self.speeds = speeds
        self.corner_deg = corner_deg
        self.through = through
        self.radius = radius
        self.size = size


def _plan(node, setup, pose):
    """(master goal, reference dict) for a scenario from the robot's pose."""
    from master import paths

    planner = node.planner
    sc = setup.scenario
    x0, y0, th0 = pose
    if sc == "point":
        g = setup.goal if setup.goal is not None else DEFAULT_POINT
        heading = g[2] if len(g) > 2 else None
        goal = planner.point(pose, g[0], g[1], heading)
        ref = {"kind": "point", "xy": np.array([[x0, y0], [g[0], g[1]]]), "corners": [], "goal": tuple(g)}
    elif sc == "points":
        pts = setup.waypoints if setup.waypoints is not None else np.array(SQUARE)
        goal = planner.points(pose, list(pts[:, 0]), list(pts[:, 1]), stop=not setup.through)
        xy = _distinct(np.vstack([[x0, y0], pts]))
        ref = {"kind": "path", "xy": xy, "corners": list(range(1, len(xy) - 1)), "goal": tuple(pts[-1])}
    elif sc in ("circle", "lemniscate"):
        if sc == "circle":
            path = paths.circle(setup.radius or CIRCLE_R, x0, y0, th0)
        else:
            path = paths.lemniscate(setup.size or LEMNISCATE_A, x0, y0, th0)
        goal = planner.curve(pose, path, sc)
        xy = np.column_stack([np.array(path.x, dtype=float), np.array(path.y, dtype=float)])
        ref = {"kind": "path", "xy": xy, "corners": [], "goal": tuple(xy[-1])}
    elif sc == "zigzag":
        zz = dict(ZIGZAG)
        if setup.corner_deg is not None:
            zz["corner_deg"] = setup.corner_deg
        xs, ys = paths.zigzag_points(zz["legs"], zz["leg_m"], zz["corner_deg"], x0, y0, th0)
        goal = planner.path(pose, xs, ys, None, kind="zigzag", corners="round" if setup.through else "stop")
        xy = np.column_stack([xs, ys])
        ref = {"kind": "path", "xy": xy, "corners": list(range(1, len(xy) - 1)), "goal": tuple(xy[-1])}
    else:  # path: a waypoint file, laid out from the robot's start
        xy = setup.waypoints
        sp = list(setup.speeds) if setup.speeds is not None else None
        goal = planner.path(pose, list(xy[:, 0]), list(xy[:, 1]), sp, kind="path",
                            corners="round" if setup.through else "stop")
        turns = tracking.turn_angles(xy) if len(xy) > 2 else np.zeros(0)
        ref = {"kind": "path", "xy": xy, "corners": [i + 1 for i, a in enumerate(turns) if abs(a) > math.radians(30)],
               "goal": tuple(xy[-1])}
    ref["start"] = pose
    return goal, ref


def run(setup, awc="static", controller=None, seed=0, slave_config=None, master_config=None, motors=None,
        geometry=None, cpu="central", cpu_factor=1.0, uart_faults=None, timeout_s=None):
    """Returns (result dict, trace, reference)."""
    from sim.robot_sim import RobotSim

    scfg = dict(slave_config or {})
    scfg["awc"] = awc
    mcfg = dict(master_config or {})
    check_motors(motors, scfg)
    if "w_max_rad_s" not in mcfg:
        mcfg["w_max_rad_s"] = wheel_bound(motors)
        if mcfg["w_max_rad_s"] < 1.0:
            raise DdrError("the motor model reaches only %.2g rad/s at full duty: nothing to drive with" % (
                mcfg["w_max_rad_s"]))
    if motors and "wheel_accel_rad_s2" not in mcfg:
        mcfg.update(profile_accel(motors))
    if controller is not None:
        mcfg["controller"] = controller
    pose = (0.0, 0.0, 0.0)
    if setup.scenario == "path" and setup.waypoints is not None:
        xy = setup.waypoints
        pose = (float(xy[0, 0]), float(xy[0, 1]), math.atan2(xy[1, 1] - xy[0, 1], xy[1, 0] - xy[0, 0]))
    with tempfile.TemporaryDirectory(prefix="ddr-robot-") as tmp:
        store = os.path.join(tmp, "slave.json")
        _store_settings(store, scfg)  # the slave boots with them, as a board does from its settings file
        try:
            sim = RobotSim(master_config=mcfg, motors=motors, geometry=geometry, seed=seed, cpu=cpu,
                           cpu_factor=cpu_factor, uart_faults=uart_faults, pose=pose, store_path=store)
        except ValueError as exc:
            raise DdrError("bad setting: %s" % exc) from None
        return _drive(sim, setup, geometry, timeout_s, awc, seed)


def _store_settings(path, scfg):
    """The slave's settings file with these overrides of its configuration and gains (checked by the slave's own
    config.merged first: a setting the slave would refuse is a user error here)."""
    from slave import config as slave_config
    from slave.store import Store, gains_to_e4

    try:
        merged = slave_config.merged(scfg)
    except (ValueError, TypeError) as exc:
        raise DdrError("bad slave setting: %s" % exc) from None
    cfg = {k: v for k, v in scfg.items() if not k.startswith("gains_")}
    e4 = {side: gains_to_e4(merged["gains_" + side]) for side in ("l", "r")}
    Store(os, path).save(cfg, e4)


def _drive(sim, setup, geometry, timeout_s, awc, seed):
    from master import node as node_mod
    from sim.robot_sim import true_geometry
    from sim.slave_sim import Starved

    node = sim.node
    try:
        sim.run(BOOT_S, until=lambda s: s.node.mode == node_mod.IDLE)
        if node.mode != node_mod.IDLE:
            raise DdrError("the simulated master did not find the slave (mode %s, fault %s)" % (
                MASTER_MODES[node.mode], MASTER_FAULTS[node.fault]))
        node.arm()
        sim.run(1.0, until=lambda s: s.node.mode == node_mod.ARMED)
        if node.mode != node_mod.ARMED:
            raise DdrError("the simulated slave did not arm (fault %s)" % MASTER_FAULTS[node.fault])
        try:
            goal, ref = _plan(node, setup, node.pose())
        except ValueError as exc:
            raise DdrError("bad goal: %s" % exc) from None
        node.go(goal)
        r_l, r_r, sep = true_geometry(geometry)
        geo = {"wheel_radius_m": min(r_l, r_r), "wheel_separation_m": sep}
        w_max = node.w_max
        slowest = _slowest(setup, ref, geo, w_max)  # waypoint speeds can make a path slower than its bound
        if slowest > MAX_RUN_S:
            raise DdrError("that goal would take at least %.0f s to drive (at most %.0f s: a goal nearer the start, "
                           "or faster waypoint speeds)" % (slowest, MAX_RUN_S))
        limit = timeout_s if timeout_s is not None else 4.0 * slowest + 5.0
        sim.master.cpu_reset()
        sim.slave.cpu_reset()
        trace = sim.run(limit, until=lambda s: s.node.goal is None)
        reached = node.goal is None and node.mode == node_mod.ARMED
        mrep = sim.master.cpu_report()
        srep = sim.slave.cpu_report()
        sim.run(0.3, trace=trace)  # the robot at rest after the goal: the final error is measured there
    except Starved as exc:
        raise DdrError(str(exc)) from None
    try:
        result = tracking.summary(trace, ref, geo, w_max)
    except ValueError as exc:
        raise DdrError("no metrics: %s" % exc) from None
    lost = sim.slave.counts_lost()
    result.update({
        "scenario": setup.scenario,
        "awc": awc,
        "controller": node.follower.name,
        "reached": bool(reached),
        "master_mode": MASTER_MODES[node.mode],
        "master_fault": MASTER_FAULTS[node.fault],
        "counts_lost": int(sum(lost)),
        "w_max_rad_s": w_max,
        "master_cpu_percent": round(mrep["load_percent"], 1),
        "slave_cpu_percent": round(srep["load_percent"], 1),
        "slave_tick_overruns": sim.slave.loop.overruns,
        "slave_frames_lost": node.link.frames_lost,
        "seed": seed,
    })
    order = ["scenario", "awc", "controller", "duration_s", "time_lower_bound_s", "time_ratio", "rms_error_m",
             "max_error_m", "final_error_m", "corner_overshoot_m", "saturated_fraction", "odometry_error_m"]
    out = {k: result[k] for k in order if k in result}
    out.update({k: v for k, v in result.items() if k not in out})
    return _rounded(out), trace, ref


def check_motors(motors, scfg):
    """Refuse a motor model the slave's default gains are not safe on, unless gains were given for it."""
    if not motors or "gains_l" in scfg or "gains_r" in scfg:
        return
    for side, m in sorted(motors.items()):
        k = float(m["K"])
        tau = float(m["tau_s"]) if int(m.get("order", 1)) == 1 else None
        if not K_RANGE[0] <= k <= K_RANGE[1] or (tau is not None and not TAU_RANGE[0] <= tau <= TAU_RANGE[1]):
            raise DdrError("motor %s (K %.3g, tau %s) is outside what the slave's default gains are safe on (K %g-%g, "
                           "tau %g-%g s): tune gains for it (ddr tune MODEL.json --out gains.json) and pass --gains" % (
                               side, k, "%.3g" % tau if tau is not None else "order 2", K_RANGE[0], K_RANGE[1],
                               TAU_RANGE[0], TAU_RANGE[1]))


def profile_accel(motors):
    """The speed profiles' budgets scaled to the weaker motor's acceleration from rest at full duty,
    K (1023 - dead-zone) / tau, against the placeholder's 517 rad/s^2 (master/config.py has 500 and 450 for it)."""
    from sim.plant import DEFAULT_MOTOR

    def accel(m):
        return float(m["K"]) * (1023.0 - float(m["deadzone_duty"])) / float(m.get("tau_s", DEFAULT_MOTOR["tau_s"]))

    k = min(accel(motors.get(side, DEFAULT_MOTOR)) for side in ("l", "r")) / accel(DEFAULT_MOTOR)
    k = min(max(k, 0.05), 2.0)
    return {"wheel_accel_rad_s2": round(500.0 * k, 1), "wheel_decel_rad_s2": round(450.0 * k, 1)}


def _slowest(setup, ref, geo, w_max):
    """The lower bound, or the time the waypoints' own speeds need, whichever is longer."""
    t = _bound(ref, geo, w_max)
    if setup.speeds is not None:
        xy = ref["xy"]
        seg = np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))
        v = np.minimum(setup.speeds[:-1], setup.speeds[1:])
        t = max(t, float((seg / np.maximum(v, 1e-3)).sum()))
    return t


def wheel_bound(motors=None):
    """The wheel-speed bound the master commands within (rad/s): the slave's rated top speed, or what the motors
    reach at full duty (min(omega_max, K (1023 - dead-zone)), the model's steady state) where that is lower."""
    from sim.plant import DEFAULT_MOTOR
    from slave.node import RATED_TOP_SPEED_CRAD_S

    top = RATED_TOP_SPEED_CRAD_S / 100.0
    for side in ("l", "r"):
        m = (motors or {}).get(side, DEFAULT_MOTOR)
        reach = min(float(m["omega_max_rad_s"]), float(m["K"]) * (1023.0 - float(m["deadzone_duty"])))
        top = min(top, reach)
    return top


def _distinct(xy):
    """The polyline without vertices within 1 mm of the one before (a first point where the robot starts)."""
    keep = [0] + [i for i in range(1, len(xy)) if math.hypot(*(xy[i] - xy[i - 1])) >= 1e-3]
    return xy[keep]


def _bound(ref, geo, w_max):
    r, sep = geo["wheel_radius_m"], geo["wheel_separation_m"]
    st = ref["start"]
    if ref["kind"] == "point":
        g = ref["goal"]
        return tracking.time_lower_bound_point(st[:2], st[2], g[:2], r, sep, w_max, g[2] if len(g) > 2 else None)
    return tracking.time_lower_bound_path(ref["xy"], r, sep, w_max, st[2])


def _rounded(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, (float, np.floating)):
            v = float(v)
            out[k] = v if not math.isfinite(v) else round(v, 6)
        elif isinstance(v, np.integer):
            out[k] = int(v)
        else:
            out[k] = v
    return out
