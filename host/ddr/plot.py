# Plots (the only module that imports matplotlib): velocity-loop comparisons as PNG files.
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ddr.hwmodel import static_speed  # noqa: E402


def velocity_comparison(runs, path, title):
    """runs: list of (label, result, trace). Wheel speed and duty of the left wheel, one line per run."""
    fig, (ax_w, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    first = runs[0][2]
    ax_w.plot(first["t_s"], first["setpoint_l"], "k--", lw=1, label="setpoint")
    for label, result, trace in runs:
        ax_w.plot(trace["t_s"], trace["omega_true_l"], lw=1.2,
                  label="%s (overshoot %.1f %%, IAE %.2f)" % (label, result["overshoot_percent"], result["iae"]))
        ax_u.plot(trace["t_s"], trace["duty_l"], lw=1, label=label)
    ax_w.set_ylabel("wheel speed, rad/s")
    ax_w.legend(fontsize=8)
    ax_w.grid(alpha=0.3)
    ax_u.set_ylabel("duty")
    ax_u.set_xlabel("time, s")
    ax_u.axhline(1023, color="grey", lw=0.5)
    ax_u.grid(alpha=0.3)
    ax_w.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sysid_report(result, path, simulate):
    """Measured against simulated speed for every dataset and side, and the static curves."""
    sides = list(result["sides"])
    n = max(len(res["records"]) for res in result["sides"].values())
    fig, axes = plt.subplots(n + 1, len(sides), figsize=(6 * len(sides), 2.6 * (n + 1)), squeeze=False)
    for j, side in enumerate(sides):
        res = result["sides"][side]
        m = res["model"]
        for i, rec in enumerate(res["records"]):
            ax = axes[i][j]
            ax.plot(rec.t, rec.omega[side], lw=0.8, label="logged")
            ax.plot(rec.t, simulate(m, rec.duty[side], rec.dt, result["window"]), lw=0.8,
                    label="model (fit %.1f %%)" % res["fits"][i])
            ax.set_title("%s, side %s" % (rec.name.split("/")[-1], side), fontsize=9)
            ax.set_ylabel("rad/s")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
        ax = axes[n][j]
        pts = res["static"]["points"]
        if pts:
            u = [p[0] for p in pts]
            ax.plot(u, [p[1] for p in pts], ".", ms=4, label="plateaus")
        uu = np.linspace(-1023, 1023, 400)
        ax.plot(uu, static_speed(m, uu), lw=1, label="K %.4g, dead-zone %.0f, bound %.1f" % (
            m["K"], m["deadzone_duty"], m["omega_max_rad_s"]))
        ax.set_xlabel("duty")
        ax.set_ylabel("steady rad/s")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def tune_report(curves, path, title):
    """curves: list of (label, t, speed, duty, setpoint) for one wheel."""
    fig, (ax_w, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for label, t, w, u, sp in curves:
        ax_w.plot(t, w, lw=1.2, label=label)
        ax_u.plot(t, u, lw=1, label=label)
    ax_w.plot(curves[0][1], curves[0][4], "k--", lw=1, label="setpoint")
    ax_w.set_ylabel("wheel speed, rad/s")
    ax_w.legend(fontsize=8)
    ax_w.grid(alpha=0.3)
    ax_u.set_ylabel("duty")
    ax_u.set_xlabel("time, s")
    ax_u.grid(alpha=0.3)
    ax_w.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
