# Plots (the only module that imports matplotlib): velocity-loop and path-tracking comparisons as PNG files.
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ddr.hwmodel import static_speed  # noqa: E402
from ddr.tracking import cross_track  # noqa: E402


def image_types():
    """The file extensions the plots can be written as (png, pdf, svg, ...)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return set(FigureCanvasAgg.get_supported_filetypes())


_RUN_COLOURS = ("tab:green", "tab:purple", "tab:brown")  # runs; the wheels keep blue (left) and red (right)
_WHEEL_COLOURS = {"l": "tab:blue", "r": "tab:red"}
_WHEEL_NAMES = {"l": "left", "r": "right"}
_LINE_STYLES = ("-", "--", ":", "-.")  # runs of one wheel: the wheel keeps its colour, each run its style


def velocity_comparison(runs, path, title, duty_limit=1023):
    """runs: list of (label, result, trace). Both wheels' speeds (left blue, right red) and duties, one line style
    per run, against the setpoints."""
    fig, (ax_w, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(9, 6.5))
    first = runs[0][2]
    windup = runs[0][1].get("scenario") == "windup"
    for side in ("l", "r"):
        c, name = _WHEEL_COLOURS[side], _WHEEL_NAMES[side]
        ax_w.plot(first["t_s"], first["setpoint_" + side], color=c, ls=(0, (1, 1)), lw=0.9, alpha=0.7,
                  label="%s setpoint" % name)
        for i, (label, result, trace) in enumerate(runs):
            ls = _LINE_STYLES[i % len(_LINE_STYLES)]
            peak = result.get("wheels", {}).get(side, result)
            what = "undershoot" if windup else "overshoot"
            ax_w.plot(trace["t_s"], trace["omega_true_" + side], color=c, ls=ls, lw=1.2,
                      label="%s, %s (%s %.1f %%, IAE %.2f rad)" % (name, label, what, peak["overshoot_percent"],
                                                                 peak["iae"]))
            ax_u.plot(trace["t_s"], trace["duty_" + side], color=c, ls=ls, lw=1, label="%s, %s" % (name, label))
    ax_w.set_ylabel("wheel speed, rad/s")
    ax_w.legend(fontsize=7)
    ax_w.grid(alpha=0.3)
    _duty_axis(ax_u, duty_limit, 7)
    ax_w.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _limit_lines(ax, duty_limit):
    for sign in (1, -1):
        ax.axhline(sign * duty_limit, color="grey", ls="-.", lw=0.8,
                   label="\u00b1%d limit" % duty_limit if sign > 0 else None)


def _duty_axis(ax, duty_limit, fontsize):
    """A duty axis as every plot draws it: the +-limit lines, the unit, time, legend and grid."""
    _limit_lines(ax, duty_limit)
    ax.set_ylabel("duty, counts of \u00b1%d" % duty_limit)
    ax.set_xlabel("time, s")
    ax.legend(fontsize=fontsize)
    ax.grid(alpha=0.3)


def sysid_report(result, path, simulate):
    """Measured against simulated speed for every dataset and side (the log drawn thin over a wide, pale model line,
    so the data shows through), and the static curves."""
    sides = list(result["sides"])
    n = max(len(res["records"]) for res in result["sides"].values())
    fig, axes = plt.subplots(n + 1, len(sides), figsize=(6 * len(sides), 2.8 * (n + 1)), squeeze=False)
    for j, side in enumerate(sides):
        res = result["sides"][side]
        m = res["model"]
        name = _WHEEL_NAMES.get(side, side)
        for i in range(n):
            ax = axes[i][j]
            if i >= len(res["records"]):
                ax.set_visible(False)
                continue
            rec = res["records"][i]
            ax.plot(rec.t, simulate(m, rec.duty[side], rec.dt, result["window"]), color="tab:orange", lw=2.4,
                    alpha=0.45, zorder=1, label="model (fit %.1f %%)" % res["fits"][i])
            ax.plot(rec.t, rec.omega[side], color=_WHEEL_COLOURS.get(side, "tab:blue"), lw=0.8, zorder=2,
                    label="logged, %s wheel" % name)
            ax.set_title("%s, %s wheel" % (rec.name.split("/")[-1], name), fontsize=9)
            ax.set_ylabel("wheel speed, rad/s")
            ax.set_xlabel("time, s")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
        ax = axes[n][j]
        pts = res["static"]["points"]
        if pts:
            u = [p[0] for p in pts]
            ax.plot(u, [p[1] for p in pts], ".", ms=4, color=_WHEEL_COLOURS.get(side, "tab:blue"),
                    label="plateaus, %s wheel" % name)
        uu = np.linspace(-1023, 1023, 400)
        ax.plot(uu, static_speed(m, uu), color="tab:orange", lw=1, ls="--",
                label="model: K %.4g rad/s per duty, dead-zone %.0f, bound %.1f rad/s" % (
                    m["K"], m["deadzone_duty"], m["omega_max_rad_s"]))
        ax.set_title("static curve, %s wheel" % name, fontsize=9)
        ax.set_xlabel("duty, counts of \u00b11023")
        ax.set_ylabel("steady wheel speed, rad/s")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def tune_report(sides, path, title, duty_limit=1023):
    """sides: {"l": curves, "r": curves}, curves a list of (label, t, speed, duty, setpoint): one column per wheel,
    speed above duty."""
    cols = [s for s in ("l", "r") if s in sides]
    fig, axes = plt.subplots(2, len(cols), sharex=True, figsize=(6.5 * len(cols), 6), squeeze=False)
    for j, side in enumerate(cols):
        ax_w, ax_u = axes[0][j], axes[1][j]
        name = _WHEEL_NAMES[side]
        curves = sides[side]
        for i, (label, t, w, u, sp) in enumerate(curves):
            ls = _LINE_STYLES[i % len(_LINE_STYLES)]
            ax_w.plot(t, w, ls=ls, lw=1.2, label="anti-windup %s" % label)
            ax_u.plot(t, u, ls=ls, lw=1, label="anti-windup %s" % label)
        ax_w.plot(curves[0][1], curves[0][4], "k", ls=(0, (1, 1)), lw=1, label="setpoint")
        ax_w.set_title("%s wheel" % name, fontsize=10)
        ax_w.set_ylabel("wheel speed, rad/s")
        ax_w.legend(fontsize=8)
        ax_w.grid(alpha=0.3)
        _duty_axis(ax_u, duty_limit, 8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)




def _run_label(label, result):
    parts = []
    if result.get("duration_s") is not None:
        ratio = result.get("time_ratio")
        parts.append("T %.2f s" % result["duration_s"] + (" (%.2fx bound)" % ratio if ratio is not None else ""))
    if result.get("rms_error_m") is not None:
        parts.append("RMS %.1f cm, max %.1f cm" % (100 * result["rms_error_m"], 100 * result["max_error_m"]))
    if result.get("corner_overshoot_m") is not None:
        parts.append("corner %.1f cm" % (100 * result["corner_overshoot_m"]))
    if result.get("final_error_m") is not None:
        parts.append("final %.1f cm" % (100 * result["final_error_m"]))
    return label + (": " + ", ".join(parts) if parts else "")


def _active_rows(trace, n):
    try:
        active = np.asarray(trace["active"]) > 0.5
    except (KeyError, ValueError, IndexError):
        active = np.ones(n, dtype=bool)
    return active if active.any() else np.ones(n, dtype=bool)


def _saturated_spans(t, saturated):
    """(start, width) of each run of saturated rows, a row lasting until the next tick."""
    if t.size == 0 or not saturated.any():
        return []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    edges = np.diff(np.concatenate([[0], saturated.astype(np.int8), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(float(t[a]), float(t[b - 1] - t[a] + dt)) for a, b in zip(starts, ends)]


def tracking_comparison(runs, path, title, duty_limit=1023):
    """runs: 1 to 3 of (label, result, trace, reference) as ddr.tracking.summary takes and returns them. Path in x/y
    against the reference, cross-track error over time, then per run its wheel speeds and duties."""
    n = len(runs)
    fig = plt.figure(figsize=(13, 4.6 + 2.5 * n))
    gs = fig.add_gridspec(1 + n, 2, height_ratios=[1.9] + [1.0] * n)
    ax_xy = fig.add_subplot(gs[0, 0])
    ax_e = fig.add_subplot(gs[0, 1])
    drawn = []
    shared = None
    err_max = 0.0
    for i, (label, result, trace, reference) in enumerate(runs):
        colour = _RUN_COLOURS[i % len(_RUN_COLOURS)]
        xy = np.asarray(reference["xy"], dtype=float).reshape(-1, 2)
        if not any(xy.shape == d.shape and np.array_equal(xy, d) for d in drawn):
            tag = "" if not drawn else " (%s)" % label
            ax_xy.plot(xy[:, 0], xy[:, 1], "k-", lw=1, alpha=0.7, label="reference" + tag)
            corners = list(reference.get("corners") or [])
            if corners:
                ax_xy.plot(xy[corners, 0], xy[corners, 1], "kx", ms=7, label="corners" + tag)
            start, goal = reference.get("start"), reference.get("goal")
            start = xy[0] if start is None else start
            goal = xy[-1] if goal is None else goal
            ax_xy.plot(start[0], start[1], "ko", ms=5, label="start" + tag)
            ax_xy.plot(goal[0], goal[1], "k*", ms=11, label="goal" + tag)
            drawn.append(xy)
        t = np.asarray(trace["t_s"], dtype=float)
        x, y = np.asarray(trace["x_m"], dtype=float), np.asarray(trace["y_m"], dtype=float)
        active = _active_rows(trace, t.size)
        t0 = float(t[active][0])
        ax_xy.plot(x, y, color=colour, lw=1.3, label=label)
        err = cross_track(x[active], y[active], xy)
        ax_e.plot(t[active] - t0, 100 * err, color=colour, lw=1.1, label=_run_label(label, result))
        err_max = max(err_max, 100 * float(err.max()))

        ax_w = fig.add_subplot(gs[1 + i, 0], sharex=ax_e, sharey=shared[0] if shared else None)
        ax_u = fig.add_subplot(gs[1 + i, 1], sharex=ax_e, sharey=shared[1] if shared else None)
        shared = shared or (ax_w, ax_u)
        tt = t - t0
        saturated = np.zeros(t.size, dtype=bool)
        for side in ("l", "r"):
            c, name = _WHEEL_COLOURS[side], _WHEEL_NAMES[side]
            ax_w.plot(tt, trace["setpoint_" + side], "--", color=c, lw=1, label="%s setpoint" % name)
            ax_w.plot(tt, trace["omega_true_" + side], "-", color=c, lw=1.1, alpha=0.8, label="%s true" % name)
            duty = np.asarray(trace["duty_" + side])
            saturated |= np.abs(duty) >= duty_limit
            ax_u.plot(tt, duty, "-", color=c, lw=1, label="%s duty" % name)
        _limit_lines(ax_u, duty_limit)
        spans = _saturated_spans(tt, saturated)
        if spans:
            ax_u.broken_barh(spans, (0, 1), transform=ax_u.get_xaxis_transform(), color="tab:orange", alpha=0.2,
                             label="saturated (either wheel)")
        ax_u.set_ylim(-1.15 * duty_limit, 1.15 * duty_limit)
        for ax, what in ((ax_w, "wheel speeds"), (ax_u, "duty")):
            ax.set_title("%s: %s" % (label, what), fontsize=9, color=colour)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best", ncol=2)
        ax_w.set_ylabel("wheel speed, rad/s")
        ax_u.set_ylabel("duty (of %d)" % duty_limit)
        if i == n - 1:
            ax_w.set_xlabel("time from start, s")
            ax_u.set_xlabel("time from start, s")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x, m")
    ax_xy.set_ylabel("y, m")
    ax_xy.set_title("path (true pose)", fontsize=9)
    ax_xy.grid(alpha=0.3)
    ax_xy.legend(fontsize=7, loc="best")
    ax_e.set_xlabel("time from start, s")
    ax_e.set_ylabel("cross-track error, cm")
    ax_e.set_title("distance to the reference", fontsize=9)
    ax_e.grid(alpha=0.3)
    ax_e.set_ylim(0, (err_max or 1.0) * (1.15 + 0.1 * n))  # headroom for the legend
    ax_e.legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
