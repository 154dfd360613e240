# The `ddr` command line: one entry point, subcommands, and the one place user errors become a one-line message.
import argparse
import json
import sys

from ddr.errors import DdrError

AWC_CHOICES = ("none", "clamp", "static")


def _number(kind, low=None, strict=False):
    """An argparse type: a finite number of `kind`, above `low` (strictly with strict=True)."""
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            v = _whole(text) if kind is int else None
            if v is None:
                raise argparse.ArgumentTypeError("not a number: %r" % text) from None
        if v != v or v in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError("must be finite: %r" % text)
        if low is not None and (v <= low if strict else v < low):
            raise argparse.ArgumentTypeError("must be %s %s: %r" % (">" if strict else ">=", low, text))
        return v

    return parse


def _whole(text):
    """An int flag's value written as a float (1e9, 300.0): its int when it is a whole number, else None (not a
    number); a fraction or an infinity is refused as not whole."""
    try:
        f = float(text)
    except ValueError:
        return None
    if not f.is_integer():
        raise argparse.ArgumentTypeError("must be a whole number: %r" % text)
    return int(f)


POSITIVE = _number(float, 0.0, strict=True)
NONNEG = _number(float, 0.0)
FINITE = _number(float)
SEED = _number(int, 0)
COUNT = _number(int, 1)


def BAUD(text):
    """An argparse type: a serial speed pyserial and a UART can take, 50 to 4000000 baud."""
    v = _number(int)(text)
    if not 50 <= v <= 4000000:
        raise argparse.ArgumentTypeError("must be a serial speed from 50 to 4000000 baud: %r" % text)
    return v


class _Renamed(argparse._StoreAction):
    """A value option whose first spelling is its name; the others are old spellings that still work for one release
    and say so on stderr."""

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string is not None and option_string != self.option_strings[0]:
            sys.stderr.write("ddr: %s is now %s (the old spelling goes in the next release)\n" % (
                option_string, self.option_strings[0]))
        setattr(namespace, self.dest, values)


def _plot(fn, *args):
    """Run a plotting call; an unwritable path or an unknown image type is a user error, not a traceback."""
    try:
        fn(*args)
    except (OSError, ValueError) as exc:
        raise DdrError("cannot write the plot: %s" % exc) from None


_reporter = None


def _progress(done, total, what=None):
    """Progress of long work on stderr: a bar on a terminal, one plain line a step otherwise (ddr.progress)."""
    global _reporter
    from ddr.progress import Reporter

    if _reporter is None:
        _reporter = Reporter()
    _reporter(done, total, what)
    if done >= total:
        _reporter = None


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "inf" if v == float("inf") else "%.3g" % v
    return str(v)


def to_json(obj):
    """JSON text; an infinite value (a run that never settles) becomes null, which JSON can carry."""
    def clean(v):
        if isinstance(v, float) and v in (float("inf"), float("-inf")):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(obj))


def print_table(rows, columns):
    cells = [[_fmt(r[c]) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths)))
    for row in cells:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths)))


def _sim_config(args, gains_file=None):
    """Firmware configuration overrides from the command line (the rest stays at the firmware's defaults); gains
    from a gains file, with --kp/--ki/--awc-gain given on the command line applied over them."""
    from slave import config

    estimator = args.estimator or config.DEFAULTS["estimator"]
    for flag, value, uses in (("--ma-window", args.ma_window, "ma"), ("--pll-bandwidth", args.pll_bandwidth, "pll")):
        if value is not None and estimator != uses:
            raise DdrError("%s is for the %s estimator, and this run's is %s%s: give --estimator %s or drop %s" % (
                flag, uses, estimator, "" if args.estimator else " (the firmware's default)", uses, flag))
    cfg = {}
    for key in ("decode", "estimator", "ma_window", "pll_bandwidth", "loop_hz"):
        if getattr(args, key) is not None:
            cfg[key] = getattr(args, key)
    if args.no_hint:
        cfg["direction_hint"] = False
    for side in ("l", "r"):
        gains = dict(gains_file["gains_" + side]) if gains_file else dict(config.DEFAULT_GAINS)
        for key in ("kp", "ki", "awc_gain"):
            if getattr(args, key) is not None:
                gains[key] = getattr(args, key)
        if gains != config.DEFAULT_GAINS:
            cfg["gains_" + side] = gains
    _check_gains(args, cfg)
    return cfg


def _check_gains(args, cfg):
    """The gains must be ones the slave would accept: slave.config's own check (stable, damped, awc_gain * dt <= 1
    with this estimator and loop rate), so a run never starts from settings the firmware refuses."""
    from slave import config

    try:
        config.merged(cfg)
    except ValueError as exc:
        if not str(exc).startswith("gains_"):
            return  # not about the gains: the simulator names it
        given = ["--%s %g" % (k.replace("_", "-"), getattr(args, k)) for k in ("kp", "ki", "awc_gain")
                 if getattr(args, k) is not None]
        what = " ".join(given) if given else ("the gains in " + args.gains if args.gains else "the default gains")
        verb = "is" if len(given) == 1 else "are"
        raise DdrError("%s %s outside the slave's safe settings: %s; see docs/anti-windup.md" % (what, verb, exc)) \
            from None


ROBOT_COLUMNS = ["scenario", "awc", "controller", "reached", "duration_s", "time_ratio", "rms_error_m", "max_error_m",
                 "final_error_m", "corner_overshoot_m", "saturated_fraction", "odometry_error_m"]


def _robot_setup(args):
    from ddr import robotrun

    goal = None
    if args.goal is not None:
        try:
            goal = tuple(float(v) for v in args.goal.split(","))
        except ValueError:
            raise DdrError("--goal takes X_M,Y_M or X_M,Y_M,HEADING_RAD, not %r" % args.goal) from None
        if len(goal) not in (2, 3) or not all(abs(v) < 1e3 for v in goal):  # (NaN fails this too)
            raise DdrError("--goal takes X_M,Y_M or X_M,Y_M,HEADING_RAD, finite and within 1000 m, not %r" % args.goal)
        if args.scenario != "point":
            raise DdrError("--goal is for the point scenario")
    waypoints = speeds = None
    if args.file is not None:
        if args.scenario not in ("path", "points"):
            raise DdrError("--file is for the path and points scenarios")
        from ddr.waypoints import load_waypoints

        waypoints, speeds = load_waypoints(args.file, args.w_max)
        from master import paths

        if len(waypoints) > paths.MAX_POINTS:
            raise DdrError("%s: %d waypoints, the master holds at most %d" % (args.file, len(waypoints),
                                                                              paths.MAX_POINTS))
        if abs(waypoints).max() > 1e3:
            raise DdrError("%s: waypoints must lie within 1000 m of the origin" % args.file)
        if speeds is not None and speeds.min() < 0.02:
            raise DdrError("%s: v_m_s must be at least 0.02 m/s (the slowest the master creeps)" % args.file)
    elif args.scenario == "path":
        raise DdrError("the path scenario needs --file WAYPOINTS.csv (columns x_m,y_m and optionally v_m_s)")
    for flag, value, scenarios in (("--corner-deg", args.corner_deg, ("zigzag",)),
                                   ("--corners", args.corners, ("points", "zigzag", "path")),
                                   ("--radius", args.radius, ("circle",)), ("--size", args.size, ("lemniscate",))):
        if value is not None and args.scenario not in scenarios:
            raise DdrError("%s is for the %s scenario%s" % (flag, " and ".join(scenarios), "s" if len(scenarios) > 1
                                                                else ""))
    return robotrun.Setup(args.scenario, goal=goal, waypoints=waypoints, speeds=speeds, corner_deg=args.corner_deg,
                          through=_through(args), radius=args.radius, size=args.size)


def _through(args):
    if args.corners is None:
        return args.scenario in ("zigzag", "path")
    return args.corners == "round"


def _robot_run(args, awc, controller):
    from ddr import models, robotrun

    motors = models.load_model(args.model) if args.model else None
    cfg = _sim_config(args, models.load_gains(args.gains) if args.gains else None)
    mcfg = {"w_max_rad_s": args.w_max} if args.w_max is not None else None
    geometry = {"radius_mismatch": args.radius_mismatch} if args.radius_mismatch else None
    return robotrun.run(_robot_setup(args), awc, controller, args.seed, cfg, mcfg, motors, geometry, cpu=args.cpu,
                        cpu_factor=args.cpu_factor)


def _check_outputs(args, files=(("--csv", "csv"),), plots=(("--plot", "plot"),)):
    """Refuse unwritable output paths before any work (ddr.outputs.check): files and plots are (flag, attribute of
    args) pairs; a plot's format comes from its suffix."""
    from ddr import outputs

    inputs = [(flag, getattr(args, attr, None)) for flag, attr in (("--model", "model"), ("--gains", "gains"),
                                                                   ("--file", "file"))]
    inputs += [(None, path) for path in getattr(args, "files", None) or ()]  # (sysid's logs)
    for flag, attr in list(files) + list(plots):
        if getattr(args, attr, None) == "-":  # (log, bench-motor and gains pull print nothing else there)
            raise DdrError("%s -: this command prints its table or JSON on stdout, so %s takes a file name" % (
                flag, flag))
    outputs.check([(flag, getattr(args, attr, None)) for flag, attr in files],
                  [(flag, getattr(args, attr, None)) for flag, attr in plots], inputs=inputs)


def _write_outputs(pairs):
    """pairs: (path or None, write(path)); every one asked for is written, or (on any failure) none is: each goes to
    a temporary file first and is renamed into place when all are written (ddr.outputs.write_all)."""
    from ddr import outputs

    outputs.write_all([(path, write) for path, write in pairs if path])


def _trace_and_plot(args, trace, plot_to):
    """sim run's outputs: the plot (plot_to(path)) and the trace CSV, all or none."""
    _write_outputs([(args.plot, plot_to), (args.csv, trace.write_csv)])


def _reached(*results):
    """0, or 1 with a line on stderr naming the runs whose goal did not end as planned."""
    missed = [r for r in results if not r["reached"]]
    for r in missed:
        sys.stderr.write("ddr: %s (%s, %s): the goal was not reached: master %s, fault %s\n" % (
            r["scenario"], r["awc"], r["controller"], r["master_mode"], r["master_fault"]))
    return 1 if missed else 0


def cmd_sim_run(args):
    from ddr import robotrun, simrun

    from ddr import models

    _check_outputs(args)
    robot_only = [f for f in ("goal", "file", "controller", "corner_deg", "corners", "radius", "size", "w_max")
                  if getattr(args, f) is not None] + (["radius_mismatch"] if args.radius_mismatch else [])
    if args.scenario in robotrun.SCENARIOS:
        if args.target is not None:
            raise DdrError("--target is for the velocity-step scenario")
        result, trace, ref = _robot_run(args, args.awc, args.controller)
        from ddr import plot

        _trace_and_plot(args, trace, lambda path: plot.tracking_comparison(
            [(args.awc, result, trace, ref)], path, "%s, %s, anti-windup %s" % (args.scenario, result["controller"],
                                                                               args.awc)))
        if args.json:
            print(to_json(result))
        else:
            print_table([result], ROBOT_COLUMNS)
        return _reached(result)
    if robot_only:
        raise DdrError("--%s is for the robot scenarios (%s)" % (robot_only[0].replace("_", "-"),
                                                                 ", ".join(robotrun.SCENARIOS)))
    motors = models.load_model(args.model) if args.model else None
    simrun.check_target(args.scenario, args.target, motors)  # (the default target too: a slow model's bound is lower)
    cfg = _sim_config(args, models.load_gains(args.gains) if args.gains else None)
    result, trace = simrun.run(args.scenario, args.awc, args.target, args.seed, cfg, motors, cpu=args.cpu,
                               cpu_factor=args.cpu_factor)
    from ddr import plot

    _trace_and_plot(args, trace, lambda path: plot.velocity_comparison([(args.awc, result, trace)], path,
                                                                       args.scenario))
    if args.json:
        print(to_json(result))
    else:
        peak = "undershoot_percent" if args.scenario == "windup" else "overshoot_percent"
        print_table([result], ["scenario", "awc", "target_rad_s", peak, "settling_s", "iae", "saturated_fraction",
                               "counts_lost"])
    return 0


def cmd_sim_compare(args):
    from ddr import robotrun

    rows = []
    controllers = [args.controller] if args.controller else list(robotrun.CONTROLLERS)
    total = len(controllers) * len(AWC_CHOICES)
    for controller in controllers:
        for awc in AWC_CHOICES:
            result, _, _ = _robot_run(args, awc, controller)
            rows.append(result)
            _progress(len(rows), total)
    if args.json:
        print(to_json(rows))
    else:
        print_table(rows, ROBOT_COLUMNS)
    return _reached(*rows)


def cmd_sim_demo(args):
    """The zig-zag with no anti-windup, clamping and the static AWC side by side: a table, a JSON file, a PNG."""
    import os

    from ddr import plot, robotrun

    from ddr import outputs

    outputs.check(folders=[("--out-dir", args.out_dir)])
    outputs.make_folder("--out-dir", args.out_dir)  # before the runs: a folder that cannot be made fails at once
    runs = []
    rows = []
    for awc in AWC_CHOICES:
        result, trace, ref = robotrun.run(robotrun.Setup("zigzag", corner_deg=args.corner_deg, through=True), awc,
                                          args.controller, args.seed)
        runs.append((awc, result, trace, ref))
        rows.append(result)
        _progress(len(rows), len(AWC_CHOICES))
    png = os.path.join(args.out_dir, "zigzag.png")
    doc = os.path.join(args.out_dir, "zigzag.json")

    def write_doc(path):
        with open(path, "w") as f:
            f.write(to_json(rows) + "\n")

    _write_outputs([(png, lambda path: plot.tracking_comparison(
        runs, path, "zig-zag, %g-degree corners: no anti-windup, clamping, static AWC" % args.corner_deg)),
        (doc, write_doc)])
    print_table(rows, ROBOT_COLUMNS)
    print("wrote %s and %s" % (png, doc))
    return 0


def cmd_sim_encoders(args):
    from ddr import encbudget

    irq = {"gc_interval_us": args.gc_interval_ms * 1000.0} if args.gc_interval_ms else None
    if args.rated is not None and args.rated > 100.0:
        raise DdrError("--rated must be at most 100 rad/s (what SET_SPEED accepts)")
    if args.duration > 60.0:
        raise DdrError("--duration must be at most 60 s a row")
    if irq:
        from sim.irq import DEFAULT_IRQ, GC_INTERVAL_MIN_PAUSES

        least_ms = GC_INTERVAL_MIN_PAUSES * DEFAULT_IRQ["gc_pause_us"] / 1000.0
        if args.gc_interval_ms < least_ms:
            raise DdrError("--gc-interval-ms %g: a GC pause lasts %g ms, so pauses at least %g ms apart (0: none); "
                           "closer, the GC takes over half the CPU" % (args.gc_interval_ms,
                                                                      DEFAULT_IRQ["gc_pause_us"] / 1000.0, least_ms))
    rows = encbudget.table(duration_s=args.duration, irq=irq, hint=not args.no_hint, progress=_progress)
    if args.rated is None:
        from slave import node

        args.rated = node.RATED_TOP_SPEED_CRAD_S / 100.0
    best = encbudget.default_mode(rows, args.rated)
    if args.json:
        print(to_json({"rows": rows, "rated_rad_s": args.rated, "default_mode": best}))
    else:
        print_table(rows, ["mode", "speed_rad_s", "starved", "covered_s", "count_error", "ideal_counts", "irq_dropped",
                           "missed_transitions", "queue_max", "callbacks_cpu_percent"])
        print("count_error: |ideal - decoded| counts; an edge counted the wrong way is off by 2, so it can exceed "
              "ideal_counts")
        if any(r["starved"] for r in rows):
            print("starved: the callbacks took the whole CPU and the main loop stalled; the simulation stops there, "
                  "so that row's counts cover covered_s of simulated time, not the %g s asked for" % args.duration)
        print("finest mode with no loss up to 1.1 x %g rad/s and the CPU budget held at it (pessimistic costs): %s"
              % (args.rated, "x%d" % best if best else "none"))
    return 0


def cmd_sim_bench_motor(args):
    from ddr import benchmotor, experiments, models

    profile = experiments.from_args(args)
    motors = models.load_model(args.model) if args.model else None
    return benchmotor.run_sim(profile, args.side, args.out, motors, args.seed, args.noise, args.model)


def cmd_bench_motor(args):
    from ddr import benchmotor, experiments

    return benchmotor.run_port(args.port, experiments.from_args(args), args.side, args.out, args.ttl_ms,
                               args.refresh, args.timeout)


def cmd_log(args):
    from ddr import logger

    return logger.run(args.port, args.out, args.duration, args.frames, args.timeout)


def cmd_gains(args):
    from ddr import gains

    return gains.main(args.action, args.port, args.file)


def cmd_sysid(args):
    from ddr import hwmodel, models, sysid

    sides = ("l", "r") if args.side == "both" else (args.side,)
    if args.out and len(sides) < 2:
        raise DdrError("--out needs both sides (--side both): a model file holds l and r")
    _check_outputs(args, files=(("--out", "out"),))
    result = sysid.identify(args.files, sides, args.order, args.window, args.cpr, progress=_progress)
    doc = sysid.model_json(result)

    def plot_to(path):
        from ddr import plot

        plot.sysid_report(result, path, hwmodel.simulate)

    _write_outputs([(args.out, lambda tmp: models.write_json(tmp, doc)), (args.plot, plot_to)])
    if args.json:
        out = {"model": doc, "sides": {}}
        for side, res in result["sides"].items():
            out["sides"][side] = {"fit_percent": res["fits"], "fitted_on": res["datasets"],
                                  "cross_validation": res["cross_validation"],
                                  "ma_noise_rad_s": res["ma_noise_rad_s"], "coupling_fraction": res["coupling_fraction"],
                                  "steps_found": len(res["steps"])}
        print(to_json(out))
        return 0
    for side, res in result["sides"].items():
        m = res["model"]
        extra = " zeta %.3g wn %.3g" % (m["zeta"], m["wn"]) if m["order"] == 2 else ""
        print("side %s: order %d, K %.5g rad/s per duty, tau %.4g s%s, dead-zone %.1f duty, bound %.2f rad/s" % (
            side, m["order"], m["K"], m["tau_s"], extra, m["deadzone_duty"], m["omega_max_rad_s"]))
        for name, fit in zip(res["datasets"], res["fits"]):  # (only the logs that drive this side)
            print("  fit %.1f %% on %s" % (fit, name))
        if res["cross_validation"]:
            print("  cross-validation (row: model from, column: tested on; %s): %s" % (
                ", ".join(res["datasets"]), res["cross_validation"]))
        if res["ma_noise_rad_s"]:
            print("  speed noise by moving-average window: " + ", ".join(
                "n=%d %.3f rad/s" % kv for kv in sorted(res["ma_noise_rad_s"].items())))
        if res["coupling_fraction"] is not None:
            print("  coupling: %.4f of the other wheel's speed while only the other wheel is driven"
                  % res["coupling_fraction"])
    if args.out:
        print("wrote " + args.out)
    return 0


def cmd_tune(args):
    from ddr import models, tune

    motors = models.load_model(args.model)
    if (args.zeta is not None or args.wn is not None) and (args.settling is not None or args.overshoot is not None):
        raise DdrError("give either --zeta/--wn or --settling/--overshoot, not both")
    _check_outputs(args, files=(("--out", "out"),))
    kw = {"do_optimize": args.optimize, "settling": args.settling, "overshoot": args.overshoot}
    if args.zeta is not None:
        kw["zeta"] = args.zeta
    if args.wn is not None:
        kw["wn"] = args.wn
    gains = tune.tune(motors, progress=_progress if args.optimize else None, **kw)
    gains["model"] = args.model

    def plot_to(path):
        import numpy as np

        from ddr import plot
        from slave.pi import AWC_CLAMP, AWC_NONE, AWC_STATIC

        sides = {}
        for side in ("l", "r"):
            m, g = motors[side], gains[side]
            sim = tune.LoopSim(m)
            target = 0.9 * m["omega_max_rad_s"]
            sides[side] = []
            for label, awc in (("none", AWC_NONE), ("clamp", AWC_CLAMP), ("static", AWC_STATIC)):
                t, w, u = sim.run(g["kp"], g["ki"], awc, g["awc_gain"], lambda s: target, 1.2)
                sides[side].append((label, t, w, u, np.full(t.size, target)))
        plot.tune_report(sides, path, "tuned gains on the model: a step to 0.9 x each wheel's bound")

    _write_outputs([(args.out, lambda tmp: models.write_json(tmp, gains)), (args.plot, plot_to)])
    if args.json:
        print(to_json(gains))
        return 0
    for side in ("l", "r"):
        g = gains[side]
        d = g["design"]
        print("side %s: kp %.4g duty per rad/s, ki %.4g duty per rad, awc_gain %.4g /s  (SET_GAINS %d %d %d)" % (
            side, g["kp"], g["ki"], g["awc_gain"], g["kp_e4"], g["ki_e4"], g["awc_e4"]))
        print("  on the model, step to 0.9 x bound: overshoot %.2f %% and IAE %.3g with static AWC; "
              "%.2f %% and %.3g without" % (d["step_0.9_overshoot_percent"], d["step_0.9_iae"],
                                           d["no_awc_overshoot_percent"], d["no_awc_iae"]))
    p = gains["position"]
    print("position loop (starting values): k_rho %.3g, k_alpha %.3g, k_beta %.3g (v_max %.3g m/s)" % (
        p["k_rho"], p["k_alpha"], p["k_beta"], p["v_max_m_s"]))
    if args.out:
        print("wrote " + args.out)
    return 0


FAULT_INVARIANTS = (  # (figure, what must hold, the check on the result)
    ("crashes", "0: no firmware exception", lambda r: r["crashes"] == 0),
    ("corrupt_accepted", "<= corrupt_accept_bound (CRC-16 odds, p < 1e-3)",
     lambda r: r["corrupt_accepted"] <= r["corrupt_accept_bound"]),
    ("estopped", "yes: the ESTOP was obeyed", lambda r: r["estopped"]),
    ("nonzero_duty_after_estop", "0 ticks with a motor driven", lambda r: r["nonzero_duty_after_estop"] == 0),
)


def cmd_sim_faults(args):
    from ddr import faults

    result = faults.run(args.seed, progress=_progress)
    checks = [(name, rule, bool(ok(result))) for name, rule, ok in FAULT_INVARIANTS]
    passed = all(ok for _, _, ok in checks)
    if args.json:
        print(to_json(dict(result, invariants={name: ok for name, _, ok in checks}, verdict="PASS" if passed
                           else "FAIL")))
        return 0 if passed else 1
    rows = []
    for k, v in result.items():
        for name, value in (v.items() if isinstance(v, dict) else [(None, v)]):
            key = k if name is None else "%s.%s" % (k, name)
            value = ("yes" if value else "no") if isinstance(value, bool) else value
            rows.append({"figure": key, "value": value, "must be": "", "verdict": ""})
    by_name = {r["figure"]: r for r in rows}
    for name, rule, ok in checks:
        by_name[name]["must be"] = rule
        by_name[name]["verdict"] = "PASS" if ok else "FAIL"
    print_table(rows, ["figure", "value", "must be", "verdict"])
    print("%s: %d of %d invariants hold" % ("PASS" if passed else "FAIL", sum(ok for _, _, ok in checks), len(checks)))
    return 0 if passed else 1


def cmd_sim_serve(args):
    from ddr import serve

    if args.robot:
        return serve.serve_robot(args)
    if args.key_file:
        raise DdrError("--key-file is the robot's (ddr sim serve --robot)")
    return serve.serve_slave(args)


def cmd_sim_budget(args):
    from sim import budget
    from sim.slave_sim import Starved

    for speed in args.speed:  # every value before the first run
        if speed > 100.0:
            raise DdrError("--speed %g: the budget speed must be above 0 and at most 100 rad/s (what SET_SPEED "
                           "accepts)" % speed)
    if args.duration > 600.0:
        raise DdrError("--duration %g: the budget measures 1 to 600 s" % args.duration)
    rows = []
    for speed in args.speed:
        try:
            r = budget.run(speed, duration_s=args.duration, cpu=args.cpu, cpu_factor=args.cpu_factor, seed=args.seed)
        except Starved as exc:
            r = {"speed_rad_s": speed, "cpu": args.cpu, "slave_mode": "STARVED", "note": str(exc)}
        except ValueError as exc:
            raise DdrError(str(exc)) from None
        r["cpu_left_percent"] = round(100.0 - r["cpu_load_percent"], 1) if "cpu_load_percent" in r else None
        r["verdict"] = _budget_verdict(r)
        for k in ("cpu_load_percent", "cpu_callbacks_percent", "cpu_main_percent", "tick_overruns",
                  "tick_jitter_max_us", "counts_lost", "telemetry_hz", "heartbeat_hz", "speed_measured_rad_s"):
            r.setdefault(k, None)
        rows.append(r)
        if not args.json:
            _progress(len(rows), len(args.speed))
    if args.json:
        print(to_json(rows))
    else:
        print_table(rows, ["speed_rad_s", "speed_measured_rad_s", "cpu", "cpu_load_percent", "cpu_callbacks_percent", "cpu_main_percent",
                           "tick_overruns", "tick_jitter_max_us", "counts_lost", "telemetry_hz", "heartbeat_hz",
                           "verdict"])
    return 0


def _budget_verdict(r):
    """The budget of BRIEF section 8: 0 overruns, jitter < 20 % of the period, no count lost, >= 15 % CPU left."""
    if r.get("slave_mode") == "STARVED":
        return "starved"
    bad = []
    if r["slave_mode"] != "ARMED" or abs(r["speed_measured_rad_s"] - r["speed_rad_s"]) > 0.05 * r["speed_rad_s"]:
        bad.append("speed not reached")
    if r["tick_overruns"]:
        bad.append("overruns")
    if r["tick_jitter_max_us"] >= 0.2 * r["tick_period_us"]:
        bad.append("jitter")
    if r["counts_lost"]:
        bad.append("counts")
    if r["cpu_load_percent"] > 85.0:
        bad.append("cpu")
    verdict = "ok" if not bad else "over: " + ",".join(bad)
    return verdict + (" (above rated)" if r.get("above_rated") else "")


def cmd_flash(args):
    from ddr import deploy

    deploy.flash(args.port, args.firmware, dry_run=args.dry_run, baud=args.baud, flash_mode=args.flash_mode)
    return 0


def cmd_deploy(args):
    from ddr import deploy

    deploy.deploy(args.board, args.port, dry_run=args.dry_run, settings=args.settings, frozen=args.frozen)
    return 0


def cmd_firmware(args):
    from ddr import firmware

    firmware.build(args.board, args.micropython, dry_run=args.dry_run)
    return 0


def cmd_provision(args):
    from ddr import provision

    provision.check(args.ssid, args.key_file, args.force)  # (before asking for a password)
    password = provision.read_password(args.password_file, args.open, args.ssid)
    provision.provision(args.port, args.ssid, password, key_file=args.key_file, force=args.force,
                        dry_run=args.dry_run)
    return 0


def cmd_bench(args):
    from ddr import bench

    if args.calibrate:
        from ddr import cpucal

        result = cpucal.measure()
        if args.master_only:
            from sim.cpu import load_table

            result = cpucal.keep_slave(result, load_table())
        path = cpucal.write(result)
        print("wrote %s (factors: %s)" % (path, result["factor"]))
        print_table([{"path": k, "unix_us": result["unix_us"].get(k), "central_us": v,
                      "pessimistic_us": result["board_us"]["pessimistic"][k]}
                     for k, v in sorted(result["board_us"]["central"].items())],
                    ["path", "unix_us", "central_us", "pessimistic_us"])
        return 0
    result = bench.run_all(progress=_progress)
    machine = _this_machine()
    if args.json:
        print(to_json(dict(result, measured_on=machine, measured_here=sorted(k for k in result if k in MACHINE_FIGURES))))
    else:
        print("figures marked * are timed on this machine (%s), not on the ESP8266; the rest are the board's, from "
              "its CPU calibration (sim/cpu_costs.json) and image" % machine)
        for k, v in result.items():
            print("%-42s %s%s" % (k, _fmt(v), "  *" if k in MACHINE_FIGURES else ""))
    return 0


# bench figures that are wall-clock timings on the host running ddr bench (the rest are the board's, or ratios)
MACHINE_FIGURES = frozenset(("sim_realtime_factor", "robot_sim_realtime_factor", "sim_irq_edges_per_s",
                             "encoder_handler_ns", "empty_call_ns", "codec_us_per_frame_upy"))


def _this_machine():
    import os
    import platform

    return "%s %s, %d CPUs, Python %s" % (platform.system(), platform.machine(), os.cpu_count() or 1,
                                         platform.python_version())


def cmd_console(args):
    from ddr import console, ports

    url = args.port or ports.default_port()
    tables, open_link, keepalive_hz = console.choose(url, args.key_file, baudrate=args.baud)
    return console.run(tables, url, open_link=open_link, keepalive_hz=keepalive_hz)


def cmd_monitor(args):
    from ddr import monitor, ports

    return monitor.run(args.port or ports.default_port(), count=args.count, duration=args.duration,
                       baudrate=args.baud, sender=args.sender)


def _bench_profile_args(p):
    """The bench profiles' flags (ddr.experiments), shared by ddr bench-motor and ddr sim bench-motor."""
    p.add_argument("experiment", choices=("step", "staircase", "prbs"), help="step: 0, +u, 0, -u, 0 per amplitude; "
                   "staircase: 0 to +max to -max and back; prbs: pseudo-random +-amplitude")
    p.add_argument("--csv", "--out", dest="out", required=True, metavar="FILE.csv", help="the telemetry CSV to write, "
                   "- for stdout (--csv as in ddr sim run; --out is the same flag)")
    p.add_argument("--side", choices=("l", "r", "both"), default="both", help="which motors are driven (default both)")
    p.add_argument("--duties", metavar="U1,U2,...", help="step: amplitudes, duty (default 450,800)")
    p.add_argument("--hold", type=POSITIVE, metavar="S", help="step / staircase: seconds per level (default 1.5 / 0.6)")
    p.add_argument("--max-duty", type=_number(int, 1), metavar="DUTY", help="staircase: top duty (default 1020)")
    p.add_argument("--stair-step", type=_number(int, 1), metavar="DUTY", help="staircase: duty per stair (default 30)")
    p.add_argument("--amplitude", type=_number(int, 1), metavar="DUTY", help="prbs: duty of each bit, + or - "
                   "(default 600)")
    p.add_argument("--bit", type=POSITIVE, metavar="S", help="prbs: seconds per bit (default 0.1)")
    p.add_argument("--duration", type=POSITIVE, metavar="S", help="prbs: seconds of sequence, between 1 s rests "
                   "(default 20)")


def build_parser():
    p = argparse.ArgumentParser(prog="ddr", description="Host tools for the two-ESP8266 differential-drive robot.")
    sub = p.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("sim", help="run the simulated robot", description="The simulated slave and robot (the "
                         "boards' own firmware on simulated hardware): runs, comparisons, campaigns and a robot to "
                         "connect to.", epilog="examples:\n  ddr sim demo\n  ddr sim run zigzag --plot zz.png"
                         ).add_subparsers(dest="sim_command", required=True)
    run = sim.add_parser("run", help="run one scenario on the simulated robot (both boards) or slave",
                         description="Robot scenarios (both boards' firmware, the master following a goal): point, "
                         "points, circle, lemniscate, zigzag, path. Velocity-loop scenarios (the slave alone): "
                         "velocity-step, windup. Prints the metrics as a table (or --json), and writes the trace "
                         "(--csv) and a plot (--plot) only if the whole run succeeds.",
                         epilog="examples:\n  ddr sim run zigzag --awc static --plot zz.png\n"
                         "  ddr sim run velocity-step --model model.json --gains gains.json --json\n"
                         "  ddr sim run point --goal -1,0.5 --csv point.csv")
    run.add_argument("scenario", help="point, points, circle, lemniscate, zigzag, path, velocity-step or windup")
    run.add_argument("--goal", metavar="X_M,Y_M[,HEADING_RAD]", help="point: where to go (default 1,0)")
    run.add_argument("--file", metavar="WAYPOINTS.csv", help="path / points: waypoints (x_m,y_m[,v_m_s])")
    run.add_argument("--controller", choices=("p", "pd", "pursuit", "kanayama"),
                     help="master's path follower (default: the master's, pursuit)")
    run.add_argument("--corner-deg", type=POSITIVE, help="zigzag: turn at each corner, degrees (default 90)")
    run.add_argument("--corners", choices=("stop", "round"), help="points / zigzag / path: stop and turn in place "
                     "at each corner, or round it (the master's corner_radius_m, 5 cm) and drive through "
                     "(default: stop for points, round for zigzag and path)")
    run.add_argument("--radius", type=POSITIVE, help="circle radius, m (default 0.5)")
    run.add_argument("--size", type=POSITIVE, help="lemniscate size a, m (default 0.3)")
    run.add_argument("--radius-mismatch", type=FINITE, default=0.0, metavar="FRACTION",
                     help="robot scenarios: the simulated right wheel (1 + F/2) and left (1 - F/2) times the radius the "
                     "master believes, e.g. 0.02 (default 0: the robot as configured)")
    run.add_argument("--w-max", type=POSITIVE, help="robot scenarios: the master's wheel-speed bound, rad/s (default: "
                     "the slave's rated 40, or what the motor model reaches at full duty where lower; above that "
                     "the position loop asks for more than the wheels give, the anti-windup's regime)")
    run.add_argument("--target", type=FINITE, help="velocity-step target, rad/s: 1 <= |target| (a smaller step "
                     "measures the noise) and within the motors' bound (default 45; the placeholder motor's bound is "
                     "50)")
    run.add_argument("--awc", choices=AWC_CHOICES, default="static", help="anti-windup (default static)")
    run.add_argument("--decode", type=int, choices=(1, 2, 4), help="encoder decode mode (default: firmware's)")
    run.add_argument("--estimator", choices=("pll", "ma"), help="speed estimator (default: firmware's)")
    run.add_argument("--ma-window", type=COUNT, help="moving-average window, ticks")
    run.add_argument("--pll-bandwidth", type=POSITIVE, help="tracking-loop bandwidth, rad/s")
    run.add_argument("--loop-hz", type=COUNT, help="velocity-loop rate (the firmware accepts 100 Hz only)")
    run.add_argument("--kp", type=NONNEG, help="PI proportional gain, duty per rad/s (both wheels)")
    run.add_argument("--ki", type=NONNEG, help="PI integral gain, duty per rad (both wheels)")
    run.add_argument("--awc-gain", type=NONNEG, help="static AWC gain, 1/s (both wheels)")
    run.add_argument("--no-hint", action="store_true", help="always read the direction from the channels")
    run.add_argument("--model", metavar="MODEL.json", help="motor model to simulate (from ddr sysid)")
    run.add_argument("--gains", metavar="GAINS.json", help="PI and AWC gains (from ddr tune)")
    run.add_argument("--seed", type=SEED, default=0, help="simulation seed: the same seed gives the same run")
    run.add_argument("--cpu", choices=("central", "pessimistic"), default="central",
                     help="end of the board's CPU calibration (default central, docs/cpu.md)")
    run.add_argument("--cpu-factor", type=POSITIVE, default=1.0, help="scale every firmware CPU cost (default 1)")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--csv", metavar="FILE.csv", help="write the trace as telemetry CSV (BRIEF section 7 columns, "
                     "rad/s, duty, counts)")
    run.add_argument("--plot", metavar="FILE.png", help="write a plot of both wheels' speeds and duties (robot "
                     "scenarios: the path too); the format from the suffix: .png, .pdf, .svg")
    run.set_defaults(func=cmd_sim_run)

    demo = sim.add_parser("demo", help="the zig-zag with no AWC, clamping and static AWC side by side",
                          description="The default simulated demo (make sim): both boards follow a zig-zag with each "
                          "anti-windup variant; prints the metrics and writes FOLDER/zigzag.png and "
                          "FOLDER/zigzag.json (about 10 s).",
                          epilog="example:\n  ddr sim demo --out-dir results")
    demo.add_argument("--out-dir", "--out", dest="out_dir", default=".", metavar="FOLDER", action=_Renamed,
                      help="folder for zigzag.png and zigzag.json, made if missing (--out: the old spelling, kept "
                      "for one release)")
    demo.add_argument("--corner-deg", type=POSITIVE, default=90.0, help="turn at each corner, degrees (default 90)")
    demo.add_argument("--controller", choices=("p", "pd", "pursuit", "kanayama"),
                      help="master's path follower (default: the master's, pursuit)")
    demo.add_argument("--seed", type=SEED, default=0, help="simulation seed (default 0)")
    demo.set_defaults(func=cmd_sim_demo)

    cmp_ = sim.add_parser("compare", help="a robot scenario with every AWC variant and controller, one table",
                          description="Runs SCENARIO with no AWC, clamping and static AWC under each path follower "
                          "(or the one --controller names) and prints one table (or --json).",
                          epilog="examples:\n  ddr sim compare lemniscate\n"
                          "  ddr sim compare zigzag --controller pursuit --w-max 30")
    cmp_.add_argument("scenario", choices=("point", "points", "circle", "lemniscate", "zigzag", "path"),
                      help="the robot scenario, as for sim run")
    for a, kw in (("--goal", {"metavar": "X_M,Y_M[,HEADING_RAD]"}), ("--file", {"metavar": "WAYPOINTS.csv"}),
                  ("--corner-deg", {"type": POSITIVE}), ("--radius", {"type": POSITIVE}),
                  ("--size", {"type": POSITIVE})):
        cmp_.add_argument(a, help="as for sim run", **kw)
    cmp_.add_argument("--corners", choices=("stop", "round"), help="as for sim run")
    cmp_.add_argument("--w-max", type=POSITIVE, help="as for sim run")
    cmp_.add_argument("--radius-mismatch", type=FINITE, default=0.0, metavar="FRACTION", help="as for sim run")
    cmp_.add_argument("--model", metavar="MODEL.json", help="motor model to simulate (from ddr sysid)")
    cmp_.add_argument("--controller", choices=("p", "pd", "pursuit", "kanayama"), help="only this follower")
    cmp_.add_argument("--seed", type=SEED, default=0, help="simulation seed: the same seed gives the same run")
    cmp_.add_argument("--json", action="store_true", help="print a JSON list, one object a run")
    cmp_.set_defaults(func=cmd_sim_compare, cpu="central", cpu_factor=1.0, gains=None, decode=None,
                      estimator=None, ma_window=None, pll_bandwidth=None, loop_hz=None, no_hint=False, kp=None,
                      ki=None, awc_gain=None)

    enc = sim.add_parser("encoders", help="counts lost per decode mode and speed under the IRQ model",
                         description="Both wheels open loop at each speed, per decode mode (x4, x2, x1), through the "
                         "ESP8266's IRQ model at the pessimistic end of the CPU calibration: the count error, "
                         "dropped IRQs and callback CPU, and the finest mode that loses nothing up to 1.1 x the "
                         "rated speed (docs/encoders.md). About 20 s at the default duration.",
                         epilog="examples:\n  ddr sim encoders\n  ddr sim encoders --gc-interval-ms 1000 --json")
    enc.add_argument("--duration", type=_number(float, 0.2), default=2.0, help="seconds per speed, 0.2 to 60 "
                     "(default 2; shorter, the wheels are still accelerating from rest and the figures are of a "
                     "handful of edges)")
    enc.add_argument("--rated", type=POSITIVE, default=None,
                     help="rated top wheel speed, rad/s (default: the firmware's, docs/cpu.md)")
    enc.add_argument("--gc-interval-ms", type=NONNEG, default=0.0, metavar="MS",
                     help="a 1 ms background GC pause every MS ms, at least 2 (0: none, the firmware allocates "
                     "nothing while it drives)")
    enc.add_argument("--no-hint", action="store_true", help="always read the direction from the channels")
    enc.add_argument("--json", action="store_true", help="print one JSON object: the rows and the mode chosen")
    enc.set_defaults(func=cmd_sim_encoders)

    bm = sim.add_parser("bench-motor", help="an open-loop bench experiment on the simulated motors, to CSV",
                        description="The profiles of ddr bench-motor (the same definitions) on the simulated motors, "
                        "one row per control tick, in the telemetry CSV a real run writes plus the true wheel speeds.",
                        epilog="Example: ddr sim bench-motor staircase --side l --out stair_l.csv")
    _bench_profile_args(bm)
    bm.add_argument("--model", metavar="MODEL.json", help="motor model to simulate (default: the placeholders)")
    bm.add_argument("--noise", type=_number(float, 0.0), default=0.02, help="process noise, rad/s per tick (default 0.02)")
    bm.add_argument("--seed", type=SEED, default=0, help="simulation seed (default 0)")
    bm.set_defaults(func=cmd_sim_bench_motor)

    flt = sim.add_parser("faults", help="fault campaign on the simulated slave's command link",
                         description="A simulated master commands the slave at 50 Hz while its line suffers bit "
                         "flips, garbage, drops, duplicates, delays, disconnects, resets and an ESTOP; prints every "
                         "figure and PASS/FAIL per invariant (no crash, corrupt frames within the CRC's odds, the "
                         "ESTOP obeyed); exit 1 if one fails. About 15 s.",
                         epilog="examples:\n  ddr sim faults\n  ddr sim faults --seed 3 --json")
    flt.add_argument("--seed", type=SEED, default=0, help="seed of the faults and the simulation")
    flt.add_argument("--json", action="store_true", help="print one JSON object with the invariants and verdict")
    flt.set_defaults(func=cmd_sim_faults)

    bud = sim.add_parser("budget", help="the slave's CPU budget: both wheels at a speed, the link at its rates",
                         description="The whole slave (control loop, encoders, link at its rates) at each wheel "
                         "speed: CPU load, tick overruns and jitter, counts lost, and a verdict against BRIEF "
                         "section 8's budget (0 overruns, jitter < 20 % of the period, no count lost, >= 15 % CPU "
                         "left).",
                         epilog="examples:\n  ddr sim budget\n  ddr sim budget --speed 40 --cpu central --json")
    bud.add_argument("--speed", type=POSITIVE, nargs="+", default=[30.0, 40.0, 45.0, 50.0],
                     help="wheel speeds, rad/s, at most 100 (default 30 40 45 50; above the rated top speed the "
                          "slave's clamp is lifted for the run)")
    bud.add_argument("--cpu", choices=("central", "pessimistic"), default="pessimistic",
                     help="end of the CPU calibration (default pessimistic)")
    bud.add_argument("--cpu-factor", type=POSITIVE, default=1.0, help="scale every CPU cost (default 1)")
    bud.add_argument("--duration", type=_number(float, 1.0), default=3.0, help="seconds measured after 1 s to "
                     "settle, 1 to 600 (default 3; heartbeats come at 5 Hz and the link statistics at 1 Hz, so a "
                     "shorter window measures their rates from one or two samples)")
    bud.add_argument("--seed", type=SEED, default=0, help="simulation seed: the same seed gives the same run")
    bud.add_argument("--json", action="store_true", help="print a JSON list, one object a speed")
    bud.set_defaults(func=cmd_sim_budget)

    serve = sim.add_parser(
        "serve", help="the simulated slave (a pty) or whole robot (TCP) in real time, for any program to connect to",
        description="Runs the simulated slave, or with --robot both boards, in (scaled) real time and prints the "
                    "endpoints on its first line: the slave's pty (and socket:// URL with --tcp), or the robot's "
                    "master host link as socket://127.0.0.1:PORT with the link key's file. It never stalls on a "
                    "client that reads nothing (the bytes are dropped, as on a real link) and takes clients that "
                    "come and go.",
        epilog="examples:\n  ddr sim serve                      # the slave on a pty\n"
               "  ddr sim serve --tcp 0              # ... and on a free localhost port\n"
               "  ddr sim serve --robot --tcp 2323   # the robot: connect with ddr.link.RobotLink",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    serve.add_argument("--seed", type=SEED, default=0, help="simulation seed (default 0)")
    serve.add_argument("--store", metavar="PATH", help="the slave's settings file (default: a fresh temporary one)")
    serve.add_argument("--robot", action="store_true", help="both boards: the master's host link on --tcp")
    serve.add_argument("--tcp", type=_number(int, 0), metavar="PORT",
                       help="TCP port on 127.0.0.1 (0: any free one; default: none for the slave, 2323 for the robot); "
                            "the slave's pty and TCP port share its one UART: both hear it, two hosts "
                            "talking at once interleave")
    serve.add_argument("--speed", type=_number(float, 0.1), default=1.0, metavar="X",
                       help="simulated seconds per wall-clock second (default 1)")
    serve.add_argument("--key-file", metavar="PATH",
                       help="the robot's link key (64 hex digits; default: a fresh key in a new temporary file)")
    serve.add_argument("--pty", action="store_true",
                       help="the robot: also two read-only ptys, the slave UART's frames to and from the slave "
                            "(for ddr monitor --from master / --from slave)")
    serve.add_argument("--oled", metavar="PAGE.png", help="the robot: write its OLED page as a PNG as it changes")
    serve.set_defaults(func=cmd_sim_serve)

    si = sub.add_parser("sysid", help="identify each motor as a Hammerstein-Wiener model from bench CSV logs",
                        description="Reads bench logs (ddr bench-motor, ddr log or any CSV with t_s, duty_l/duty_r, "
                        "omega_l/omega_r), fits per wheel a dead-zone, a first- or second-order linear block and a "
                        "speed bound, and prints the fit per log, cross-validation, speed noise and coupling "
                        "(docs/modeling.md). The model file (--out) and plot are written only if all succeeds.",
                        epilog="example:\n  ddr sysid step.csv stair.csv --out model.json --plot sysid.png")
    si.add_argument("files", nargs="+", metavar="FILE.csv", help="bench logs; a staircase gives the static curve, "
                    "steps the dynamics")
    si.add_argument("--side", choices=("l", "r", "both"), default="both",
                    help="the wheel(s) to identify: l left, r right (--out needs both)")
    si.add_argument("--order", choices=("1", "2", "auto"), default="auto",
                    help="the linear block's order; auto takes 2 only when it cuts the misfit by a fifth")
    si.add_argument("--window", type=_number(int, 0), default=2,
                    help="moving-average window the logged speed went through, ticks (default 2, the firmware's; "
                         "0 for a raw speed signal)")
    si.add_argument("--cpr", type=COUNT, default=390, help="encoder counts per wheel revolution in the logs (390 "
                    "per decode mode: x1 390, x2 780, x4 1560); checked against the logs' counts and speeds")
    si.add_argument("--json", action="store_true", help="print one JSON object: the model and each side's figures")
    si.add_argument("--plot", metavar="FILE.png", help="write the logged against the modelled speed per log and "
                    "wheel, and the static curves")
    si.add_argument("--out", metavar="MODEL.json", help="write the motor model (BRIEF section 7), for ddr tune and "
                    "ddr sim run --model")
    si.set_defaults(func=cmd_sysid)

    tu = sub.add_parser("tune", help="PI, anti-windup and position-loop gains from a motor model",
                        description="Designs each wheel's PI by pole placement (--zeta/--wn or --settling/"
                        "--overshoot), optionally refines it on the nonlinear model (--optimize, a few seconds), "
                        "sweeps the static anti-windup gain, checks the design against the slave's safe settings "
                        "and prints the gains with their SET_GAINS integers (docs/anti-windup.md).",
                        epilog="examples:\n  ddr tune model.json --optimize --out gains.json --plot tune.png\n"
                        "  ddr tune model.json --settling 0.3 --overshoot 5 --json")
    tu.add_argument("model", metavar="MODEL.json", help="a motor model (ddr sysid --out)")
    tu.add_argument("--zeta", type=POSITIVE, help="closed-loop damping (default 0.9)")
    tu.add_argument("--wn", type=POSITIVE, help="closed-loop natural frequency, rad/s (default 2 / tau)")
    tu.add_argument("--settling", type=POSITIVE, help="2 %% settling time, s (with --overshoot)")
    tu.add_argument("--overshoot", type=POSITIVE, help="overshoot, percent (with --settling)")
    tu.add_argument("--optimize", action="store_true", help="refine kp, ki on the nonlinear model (a few seconds)")
    tu.add_argument("--json", action="store_true", help="print one JSON object, the gains file's content")
    tu.add_argument("--plot", metavar="FILE.png", help="write each wheel's step to 0.9 x its bound with every "
                    "anti-windup variant")
    tu.add_argument("--out", metavar="GAINS.json", help="write the gains (for ddr gains push and ddr sim run "
                    "--gains)")
    tu.set_defaults(func=cmd_tune)

    fl = sub.add_parser("flash", help="MicroPython (ESP8266_GENERIC, FLASH_2M_ROMFS) onto a board with esptool",
                        description="Checks the image (an ESP8266 MicroPython build with ROMFS support) and the board's "
                        "flash (at least 2 MB), erases it and writes the image. Download the image from "
                        "https://micropython.org/download/ESP8266_GENERIC/ (the FLASH_2M_ROMFS variant). Example: ddr "
                        "flash --port /dev/ttyUSB0 --firmware ESP8266_GENERIC-FLASH_2M_ROMFS-20260406-v1.28.0.bin")
    fl.add_argument("--port", required=True, help="the board's serial port, e.g. /dev/ttyUSB0")
    fl.add_argument("--firmware", required=True, metavar="BIN", help="the MicroPython image to write")
    fl.add_argument("--dry-run", action="store_true", help="check the image and print the esptool commands only")
    fl.add_argument("--baud", type=int, choices=(115200, 230400, 460800, 921600), default=460800,
                    help="write speed (default 460800; 115200 if writing fails)")
    fl.add_argument("--flash-mode", choices=("qio", "qout", "dio", "dout"),
                    help="SPI flash mode to write (default: the image's; some NodeMCU boards need dout)")
    fl.set_defaults(func=cmd_flash)

    dp = sub.add_parser("deploy", help="a board's firmware (ROMFS image and main.py) onto it with mpremote",
                        description="Builds the board's ROMFS image from its manifest, checks the board's ROMFS "
                        "partition, removes boot.py, deploys the image, copies main.py, checks both and resets. The "
                        "board must be at its REPL: fit the GPIO16 jumper and reset first (docs/pins.md). Running it "
                        "again redeploys cleanly. Example: ddr deploy slave --port /dev/ttyUSB0 --dry-run")
    dp.add_argument("board", choices=("slave", "master"))
    dp.add_argument("--port", required=True, help="the board's serial port, e.g. /dev/ttyUSB0")
    dp.add_argument("--dry-run", action="store_true", help="build the image and print the mpremote commands only")
    dp.add_argument("--settings", metavar="master.json", help="master: a settings file (master/config.py's keys) to "
                    "copy as :master.json, checked first as the board checks it")
    dp.add_argument("--frozen", action="store_true", help="the board runs a MicroPython with its firmware frozen in "
                    "(ddr firmware): copy main.py (and the settings) only, and check that the firmware imports")
    dp.set_defaults(func=cmd_deploy)

    fw = sub.add_parser("firmware", help="a MicroPython build with a board's firmware frozen in (Docker toolchain)",
                        description="Writes the board's frozen manifest (build/romfs/BOARD-frozen-manifest.py) and "
                        "builds ESP8266_GENERIC with it in a MicroPython v1.28.0 checkout, the port's toolchain in "
                        "Docker (larsks/esp-open-sdk, as ports/esp8266/README.md describes): the master's for boards "
                        "with 2 MB of flash or more, the slave's FLASH_1M for 1 MB boards. Frozen, the master with "
                        "Wi-Fi and the OLED needs about 17 KB of heap instead of 29 KB from ROMFS (docs/memory.md). "
                        "Both the checkout and this repository must be under your home folder, which the container "
                        "sees. Then ddr flash --firmware the image it names, and ddr deploy BOARD --frozen.",
                        epilog="Example: git clone -b v1.28.0 https://github.com/micropython/micropython ~/micropython; "
                        "ddr firmware master --micropython ~/micropython")
    fw.add_argument("board", choices=("master", "slave"))
    fw.add_argument("--micropython", required=True, metavar="DIR", help="a MicroPython v1.28.0 checkout")
    fw.add_argument("--dry-run", action="store_true", help="check, write the manifest and print the commands only")
    fw.set_defaults(func=cmd_firmware)

    pv = sub.add_parser("provision", help="the master's Wi-Fi network and a fresh link key onto it over USB",
                        description="Writes wifi.json (the network the master joins) and host.key (a fresh random "
                        "32-byte link key) to the master's filesystem over USB with mpremote, reads both back by "
                        "SHA-256, soft-resets it, and only then stores the key on this host, owner-only, where the "
                        "host tools read it. The key never goes over Wi-Fi and never appears in a command line or in "
                        "output. The board must be at its REPL: GPIO16 jumper fitted at reset (docs/pins.md).",
                        epilog="Example: ddr provision --port /dev/ttyUSB0 --ssid workshop --password-file wifi.txt; "
                        "a second robot: ... --key-file ~/.config/ddr/robot2.key")
    pv.add_argument("--port", required=True, help="the master's serial port, e.g. /dev/ttyUSB0")
    pv.add_argument("--ssid", required=True, help="the Wi-Fi network's name (1 to 32 bytes of UTF-8)")
    pw = pv.add_mutually_exclusive_group()
    pw.add_argument("--password-file", metavar="FILE", help="the WPA2 password on the file's first line (8 to 63 "
                    "printable ASCII characters, or 64 hex digits); default: asked without echo at a terminal")
    pw.add_argument("--open", action="store_true", help="an open network: no password")
    pv.add_argument("--key-file", metavar="FILE", help="where this host keeps the key (default: $DDR_KEY_FILE, else "
                    "~/.config/ddr/robot.key; written 0600, its folder made 0700)")
    pv.add_argument("--force", action="store_true", help="replace an existing key file (the robot it was for can then "
                    "no longer be driven from this host until provisioned again)")
    pv.add_argument("--dry-run", action="store_true", help="check everything and print the mpremote commands only "
                    "(the key's and the password's files as a placeholder folder)")
    pv.set_defaults(func=cmd_provision)

    co = sub.add_parser("console", help="an interactive console for the slave, or the master over its host link",
                        description="Commands for every message the host sends the slave (arm, speed, duty, gains, "
                        "config, estop, clear, ...), with names for modes, flags and results, Tab completion, history "
                        "and a live telemetry view (watch). A socket:// port that answers with the master's HELLO "
                        "gets the master's commands instead (status, arm, goto, path, circle, wait, stop, ...). "
                        "Commands come from stdin when it is not a terminal; the exit code is 1 if any of them failed. "
                        "Leaving disarms an ARMED or BENCH slave, or the robot if this console controls it.",
                        epilog="Example: ddr console --port /dev/ttyUSB0, or printf 'arm\\nspeed 10 10 --for 2\\n"
                        "status\\n' | ddr console --port /dev/pts/3 (the path ddr sim serve prints), or "
                        "ddr console --port socket://robot:2323 --key-file ~/.config/ddr/robot.key")
    co.add_argument("--port", metavar="URL", help="any pyserial URL: /dev/ttyUSB0, COM3, socket://robot:2323 "
                    "(default: the one USB serial port present)")
    co.add_argument("--baud", type=BAUD, default=115200, help="serial speed (default 115200, the slave's)")
    co.add_argument("--key-file", metavar="FILE", help="the master's link key (default: $DDR_KEY_FILE, else "
                    "~/.config/ddr/robot.key; none: the master's link is read-only)")
    co.set_defaults(func=cmd_console)

    mo = sub.add_parser("monitor", help="print every protocol frame that arrives on a port, one line each",
                        description="Decodes the binary protocol (docs/protocol.md) off a port and prints each frame: "
                        "time since start (s), direction when the message tells it, name, seq and fields by name "
                        "(modes, flags, results named). Sends nothing. On exit it prints the rejected-frame counters "
                        "to stderr.",
                        epilog="Example: ddr monitor --port /dev/ttyUSB0 --count 20, or ddr monitor --port "
                        "socket://robot:2323 | grep TELEMETRY")
    mo.add_argument("--port", metavar="URL", help="any pyserial URL (default: the one USB serial port present)")
    mo.add_argument("--baud", type=BAUD, default=115200, help="serial speed (default 115200)")
    mo.add_argument("--count", type=COUNT, help="stop after N frames (default: run until Ctrl-C)")
    mo.add_argument("--duration", type=POSITIVE, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    mo.add_argument("--from", dest="sender", choices=("master", "slave"), help="who sends on this line (one "
                    "direction of the UART: ddr sim serve --robot --pty's taps): its modes by name, its sequence "
                    "gaps (default: guessed from each message)")
    mo.set_defaults(func=cmd_monitor)

    lg = sub.add_parser("log", help="the slave's telemetry to CSV (sysid reads it as is)",
                        description="Reads the board's configuration and gains (GET_CONFIG, GET_GAINS: the slave answers "
                        "them only while DISARMED), then writes every TELEMETRY frame as a row: t_s (the slave's clock), "
                        "setpoint_l/r and omega_l/r (rad/s), duty_l/r, count_l/r, mode, flags, seq_gap (frames lost "
                        "before the row), under '#' comment lines. Rows are flushed as they come: Ctrl-C, a full disk "
                        "or a lost link keep them all (the last two exit 2).",
                        epilog="Example: ddr log --port /dev/ttyUSB0 --out run.csv --duration 30")
    lg.add_argument("--port", required=True, metavar="URL", help="any pyserial URL: /dev/ttyUSB0, socket://robot:2323, "
                    "or the pty ddr sim serve prints")
    lg.add_argument("--out", "--csv", dest="out", required=True, metavar="FILE.csv", help="the CSV to write; - for stdout")
    lg.add_argument("--duration", type=POSITIVE, metavar="S", help="stop after S seconds of telemetry, the slave's "
                    "clock (default: until Ctrl-C)")
    lg.add_argument("--frames", type=COUNT, metavar="N", help="stop after N rows (default: no limit)")
    lg.add_argument("--timeout", type=POSITIVE, default=1.0, metavar="S", help="no telemetry for S seconds means the "
                    "link is lost (default 1; the slave sends it at 50 Hz)")
    lg.set_defaults(func=cmd_log)

    bmr = sub.add_parser("bench-motor", help="an open-loop duty profile on the real motors (BENCH mode), to CSV",
                         description="Puts the slave in BENCH mode and runs the profile with SET_DUTY (renewed well "
                         "inside its ttl), logging telemetry as ddr log does. The motors are stopped (SET_DUTY 0, then "
                         "DISARMED) at the end, on Ctrl-C and on any error. Every argument is checked before the port "
                         "is opened. Put the robot on a stand: the wheels turn.",
                         epilog="Example: ddr bench-motor staircase --port /dev/ttyUSB0 --side l --out stair_l.csv")
    bmr.add_argument("--port", required=True, metavar="URL", help="any pyserial URL (the slave's USB serial port)")
    _bench_profile_args(bmr)
    bmr.add_argument("--ttl-ms", type=_number(int, 1), default=300, metavar="MS", help="each SET_DUTY's life, ms: the "
                     "slave lets go of a command older than this (default 300, the most it takes)")
    bmr.add_argument("--refresh", type=POSITIVE, default=0.1, metavar="S", help="SET_DUTY renewed every S seconds "
                     "(default 0.1; at most half the ttl)")
    bmr.add_argument("--timeout", type=POSITIVE, default=1.0, metavar="S", help="no telemetry for S seconds means the "
                     "link is lost (default 1)")
    bmr.set_defaults(func=cmd_bench_motor)

    gn = sub.add_parser("gains", help="push a gains file to the slave (read back bit-exact), or pull its gains",
                        description="push: checks FILE (the JSON ddr tune writes) by the firmware's own rules, sends "
                        "SET_GAINS per side, reads the gains back (GET_GAINS) and shows before -> after; the slave must "
                        "be DISARMED. pull: writes the board's gains in the same format (atomically), or to stdout.",
                        epilog="Example: ddr gains push gains.json --port /dev/ttyUSB0; ddr gains pull board.json "
                        "--port /dev/ttyUSB0").add_subparsers(dest="action", required=True, metavar="push|pull")
    for action, short, desc, what, kw in (
            ("push", "send a gains file, read it back bit-exact, show before -> after",
             "Checks FILE by the firmware's own rules (slave.config.check_gains, with the board's estimator and loop "
             "rate), sends SET_GAINS per side (the slave must be DISARMED; it persists them), reads them back with "
             "GET_GAINS and prints each gain before -> after. A bad file is refused before anything is sent.",
             "the gains JSON (as ddr tune --out writes it)", {}),
            ("pull", "write the board's gains as a gains file",
             "Reads both sides' gains (GET_GAINS) and writes them in ddr tune's format, atomically (a temporary file, "
             "then a rename), or to stdout.", "where to write them (default -: stdout)", {"nargs": "?"})):
        ga = gn.add_parser(action, help=short, description=desc,
                           epilog="Example: ddr gains %s %s --port /dev/ttyUSB0" % (action, "gains.json" if action ==
                                                                                   "push" else "board.json"))
        ga.add_argument("file", metavar="FILE", help=what, **kw)
        ga.add_argument("--port", required=True, metavar="URL", help="any pyserial URL (the slave's serial port)")
        ga.set_defaults(func=cmd_gains)

    bench = sub.add_parser("bench", help="performance figures (simulator speed, handler cost, CPU and RAM budgets)",
                           description="The figures of BRIEF section 8. Those marked * are timed on this machine "
                           "(simulator speed, unix-port handler and codec costs); the CPU and RAM budgets are the "
                           "board's, from its calibration (sim/cpu_costs.json) and ROMFS image. About a minute.",
                           epilog="examples:\n  ddr bench\n  ddr bench --json")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--calibrate", action="store_true",
                       help="re-measure the firmware's CPU costs and rewrite sim/cpu_costs.json (docs/cpu.md)")
    bench.add_argument("--master-only", action="store_true",
                       help="with --calibrate: keep the slave's figures on record, re-measure only the master's "
                       "(docs/cpu.md, 'Calibration across machines')")
    bench.set_defaults(func=cmd_bench)
    return _finish_parser(p)


def _join_goal(argv):
    """`--goal -1,0` as `--goal=-1,0`: argparse takes a value that starts with '-' for an option."""
    out = []
    i = 0
    while i < len(argv):
        if argv[i] == "--goal" and i + 1 < len(argv) and argv[i + 1].startswith("-") and "," in argv[i + 1]:
            out.append("--goal=" + argv[i + 1])
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


def _version():
    from importlib import metadata

    try:
        return metadata.version("ddr")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed: pip install -e .)"


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every flag's default shown where its help does not state it already (and where there is one to show);
    descriptions wrapped as usual, but a line that starts with spaces (the examples) kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS) or action.required:
            return text
        return super()._get_help_string(action)

    def _fill_text(self, text, width, indent):
        import textwrap

        return "\n".join(line if line[:1] == " " or not line else
                         textwrap.fill(line, width, initial_indent=indent, subsequent_indent=indent)
                         for line in text.splitlines())


def _parsers(parser):
    """(parser, its subparsers action or None) for this parser and every one below it."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    yield parser, subs[0] if subs else None
    for action in subs:
        for child in dict.fromkeys(action.choices.values()):  # (aliases map to the same parser)
            yield from _parsers(child)


def _finish_parser(p):
    """Applied to the whole tree (every engineer's subcommands, added anywhere in build_parser): --version, the
    help formatter with defaults, and a subcommand left out shows the list of subcommands instead of argparse's
    'required: sim_command'."""
    p.add_argument("--version", action="version", version="ddr " + _version())
    for parser, sub in _parsers(p):
        parser.formatter_class = _HelpFormatter
        if sub is not None:
            sub.required = False  # main() prints the subcommand list (argparse would name only the dest)
            sub.metavar = sub.metavar or "COMMAND"
    return p


def _missing_command(parser, args):
    """The parser on the command line's path whose subcommand was left out, or None."""
    node = parser
    while True:
        sub = next((a for a in node._actions if isinstance(a, argparse._SubParsersAction)), None)
        if sub is None:
            return None
        chosen = getattr(args, sub.dest, None)
        if chosen is None:
            return node
        node = sub.choices[chosen]


def _quiet_stdout():
    """Point stdout at /dev/null so the interpreter's last flush of what could not be written raises nothing."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # (a test's captured stdout has no descriptor)
        pass


def main(argv=None):
    import errno

    parser = build_parser()
    args = parser.parse_args(_join_goal(list(sys.argv[1:] if argv is None else argv)))
    missing = _missing_command(parser, args)
    if missing is not None:
        sys.stderr.write(missing.format_help())
        sys.stderr.write("%s: choose one of the commands above\n" % missing.prog)
        return 2
    try:
        code = args.func(args)
        sys.stdout.flush()  # a full disk or closed pipe shows here, not in the interpreter's exit
        return code
    except DdrError as exc:
        print("ddr: error: %s" % exc, file=sys.stderr)
        return getattr(exc, "exit_code", 2)  # 2: a user mistake; 1: an output that could not be written
    except KeyboardInterrupt:
        print("ddr: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `ddr ... | head`: the reader has what it wanted
        _quiet_stdout()
        return 128 + 13  # as a process killed by SIGPIPE
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            raise
        _quiet_stdout()
        print("ddr: error: cannot write the output: %s" % (exc.strerror or exc), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
