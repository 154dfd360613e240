# Plots (the only module that imports matplotlib): velocity-loop comparisons as PNG files.
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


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
