# The master's settings: robot geometry, limits, the position controller and its gains, with the checks they must pass.
#
# Geometry placeholders until the robot is measured: 35 mm wheels, 200 mm between the wheel contact points (the
# example robot of reference/control.md section 5). w_max is the slave's rated top speed (slave/node.py: 40 rad/s,
# below the placeholder motor's 50 rad/s bound): the position loop never asks for more than the slave can count.
# wheel_accel is the acceleration budget of the speed profiles: the placeholder motor at full duty accelerates at
# (K (1023 - dead-zone) - w) / tau = 520 rad/s^2 from rest and 120 rad/s^2 at 40 rad/s, so 500 asks for all it
# has: the PI saturates on every start (which is where the anti-windup earns its keep) and the robot gets as close
# to the time bound as the motors allow. Braking uses 450 (reversed duty brakes harder than it accelerates, but
# the loop lags). The gains and lags were chosen by a grid search on the point, zig-zag and lemniscate runs;
# docs/tracking.md has the search and the numbers.


def defaults():
    """The settings a master runs on without master.json, as a new dict: made when asked (the dict literal's
    bytecode stays in flash), so that the node's settings are the only such dict in RAM."""
    return {
        "wheel_radius_l_m": 0.035,
        "wheel_radius_r_m": 0.035,
        "wheel_separation_m": 0.20,
        "encoder_lines": 390,  # lines per channel: counts per wheel turn = lines x the slave's decode mode
        "w_max_rad_s": 40.0,  # wheel-speed bound for every command
        "wheel_accel_rad_s2": 500.0,  # speed profiles' acceleration budget, per wheel
        "wheel_decel_rad_s2": 450.0,  # and their braking budget (reversed duty brakes harder: 920 rad/s^2 from 40 rad/s)
        "loop_hz": 50,  # position loop and SET_SPEED rate
        "ttl_ms": 100,  # each SET_SPEED holds this long: a master that stops sending stops the robot within it
        "latency_s": 0.035,  # telemetry age + the tick + the wheel loop's response: controllers act on the pose predicted this far ahead
        "controller": "pursuit",  # p, pd, pursuit or kanayama (master/follow.py)
        "lookahead_m": 0.08,  # carrot / look-ahead distance at rest
        "lookahead_time_s": 0.08,  # look-ahead grows by speed x this
        "kp_heading": 10.0,  # p / pd: rad/s per rad of bearing error
        "kd_heading": 0.2,  # pd: rad/s per rad/s
        "kx": 10.0,  # kanayama: 1/s
        "ky": 64.0,  # kanayama: 1/m^2 (critically damped with kth: ky = kth^2 / 4)
        "kth": 16.0,  # kanayama: 1/m
        "lag_s": 0.02,  # s: the wheel loop's lag, led by a feed-forward of the reference's acceleration
        "k_along": 10.0,  # 1/s: speed per metre the robot is behind its along-track reference
        "k_turn": 12.0,  # 1/s: turn rate per rad of heading error near the end of a turn
        "tol_m": 0.005,  # a stopping end is reached within this (and below 2 cm/s)
        "corner_radius_m": 0.05,  # corners driven through are rounded by arcs of this radius
        "host_port": 2323,  # the host link's TCP port (Wi-Fi)
        "host_timeout_ms": 500,  # the controlling client is lost after this long without an authenticated frame
    }


_INTEGERS = ("encoder_lines", "loop_hz", "ttl_ms", "host_port", "host_timeout_ms")


def _check(cfg, key, lo, hi):
    """cfg[key] must be a number from lo to hi (inclusive); a whole number for the integer settings."""
    v = cfg[key]
    if key in _INTEGERS:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ValueError("%s must be a whole number from %d to %d" % (key, lo, hi))
    elif isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
        raise ValueError("%s must be a number from %g to %g" % (key, lo, hi))


def merged(overrides):
    """Defaults updated with `overrides`, checked; raises ValueError naming the bad key."""
    cfg = defaults()
    if overrides:
        for key in overrides:
            if key not in cfg:
                raise ValueError("unknown master setting " + key)
            cfg[key] = overrides[key]
    # each bound is a call, not a table: the calls stay in flash with the bytecode, a table would take RAM
    _check(cfg, "wheel_radius_l_m", 0.005, 0.5)
    _check(cfg, "wheel_radius_r_m", 0.005, 0.5)
    _check(cfg, "wheel_separation_m", 0.02, 2.0)
    _check(cfg, "encoder_lines", 1, 100000)
    _check(cfg, "w_max_rad_s", 1.0, 100.0)
    _check(cfg, "wheel_accel_rad_s2", 1.0, 5000.0)
    _check(cfg, "loop_hz", 10, 50)  # faster is more than the board's CPU can run (docs/cpu.md)
    _check(cfg, "ttl_ms", 20, 300)
    _check(cfg, "latency_s", 0.0, 0.3)
    _check(cfg, "lookahead_m", 0.01, 2.0)
    _check(cfg, "lookahead_time_s", 0.0, 2.0)
    _check(cfg, "kp_heading", 0.0, 100.0)
    _check(cfg, "kd_heading", 0.0, 10.0)
    _check(cfg, "kx", 0.0, 100.0)
    _check(cfg, "ky", 0.0, 10000.0)
    _check(cfg, "kth", 0.0, 200.0)
    _check(cfg, "k_along", 0.0, 50.0)
    _check(cfg, "lag_s", 0.0, 0.3)
    _check(cfg, "host_port", 1, 65535)
    _check(cfg, "host_timeout_ms", 200, 5000)
    _check(cfg, "wheel_decel_rad_s2", 1.0, 5000.0)
    _check(cfg, "k_turn", 0.5, 100.0)
    _check(cfg, "tol_m", 0.0005, 0.1)
    _check(cfg, "corner_radius_m", 0.0, 2.0)
    if cfg["controller"] not in ("p", "pd", "pursuit", "kanayama"):
        raise ValueError("controller must be p, pd, pursuit or kanayama")
    if 1000 % cfg["loop_hz"]:
        raise ValueError("loop_hz must divide 1000 (a whole number of ms per tick)")
    return cfg
