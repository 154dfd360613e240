# `ddr sysid`: bench logs to a Hammerstein-Wiener model per motor, with fit percentages and the checks behind them.
#
# 1. Static curve from every plateau of constant duty (staircase logs): dead-zone, gain and speed bound, each
#    direction. 2. Step estimates from every step out of rest: gain, the 63.2 % time constant, and for order 2
#    damping from the overshoot and natural frequency from the peak time. 3. Least squares on the whole records
#    (scipy), started from those. 4. Fit per dataset and cross-validated, the moving-average noise table, coupling.
import csv
import math

import numpy as np
from scipy import optimize

from ddr import hwmodel
from ddr.errors import DdrError
from sim.plant import MODEL_LIMITS, limits_error

MIN_ROWS = 50
PLATEAU_MIN_S = 0.3  # a plateau shorter than this is not steady


class Record:
    def __init__(self, name, t, duty, omega, counts):
        self.name = name
        self.t = t
        self.duty = duty  # {"l": array, "r": array}
        self.omega = omega
        self.counts = counts  # or None when the log has no count columns
        self.dt = float(np.median(np.diff(t)))


def read_csv(path):
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            # '#' lines are comments (ddr log's header: the board's settings; its gap and end notes)
            rows = [r for r in csv.reader(f) if any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise DdrError("cannot read %s: %s" % (path, exc.strerror)) from None
    except (UnicodeDecodeError, csv.Error):
        raise DdrError("%s is not a CSV text file" % path) from None
    if not rows:
        raise DdrError("%s is empty" % path)
    head = [h.strip() for h in rows[0]]
    need = ["t_s", "duty_l", "duty_r", "omega_l", "omega_r"]
    missing = [c for c in need if c not in head]
    if missing:
        raise DdrError("%s lacks the column%s %s (needs %s)" % (path, "s" if len(missing) > 1 else "",
                                                               ", ".join(missing), ", ".join(need)))
    data = rows[1:]
    if len(data) < MIN_ROWS:
        raise DdrError("%s has %d samples; system identification needs at least %d" % (path, len(data), MIN_ROWS))
    wanted = need + [c for c in ("count_l", "count_r") if c in head]
    cols = {}
    for name in wanted:  # only the columns used: others may hold anything
        i = head.index(name)
        vals = np.empty(len(data))
        for k, r in enumerate(data):
            try:
                vals[k] = float(r[i])
            except (ValueError, IndexError):
                raise DdrError("%s row %d: %s is not a number" % (path, k + 2, name)) from None
        bad = np.nonzero(~np.isfinite(vals))[0]
        if bad.size:
            raise DdrError("%s row %d: %s is not finite" % (path, int(bad[0]) + 2, name))
        cols[name] = vals
    if np.any(np.diff(cols["t_s"]) <= 0):
        raise DdrError("%s: t_s must increase from row to row" % path)
    counts = None
    if "count_l" in cols and "count_r" in cols:
        counts = {"l": cols["count_l"], "r": cols["count_r"]}
    return Record(path, cols["t_s"], {"l": np.clip(cols["duty_l"], -1023, 1023), "r": np.clip(cols["duty_r"], -1023, 1023)},
                  {"l": cols["omega_l"], "r": cols["omega_r"]}, counts)


def plateaus(rec, side, min_s=PLATEAU_MIN_S):
    """(duty, steady speed, first index, last index) for every run of constant duty at least min_s long; the
    steady speed is the mean over its second half."""
    u = rec.duty[side]
    out = []
    start = 0
    for k in range(1, u.size + 1):
        if k == u.size or u[k] != u[start]:
            if (k - start) * rec.dt >= min_s:
                half = start + (k - start) // 2
                out.append((float(u[start]), float(np.mean(rec.omega[side][half:k])), start, k - 1))
            start = k
    return out


def fit_static(points):
    """Dead-zone, gain and bound from (duty, steady speed) points of one direction (duty > 0 after sign flip)."""
    u = np.array([p[0] for p in points])
    w = np.array([p[1] for p in points])
    if u.size < 4 or np.ptp(w) <= 0:
        return None
    w_top = float(w.max())

    def resid(x):
        K, d, wmax = x
        return np.clip(K * np.maximum(u - d, 0.0), 0.0, wmax) - w

    moving = w > 0.05 * w_top
    k0 = float(np.polyfit(u[moving], w[moving], 1)[0]) if moving.sum() >= 2 else w_top / 1023.0
    d0 = min(float(u[moving].min()) if moving.any() else 0.0, 1000.0)
    sol = optimize.least_squares(resid, [max(k0, 1e-4), d0, w_top * 1.01],
                                 bounds=([1e-6, 0.0, 1e-3], [10.0, 1022.0, 1e4]))
    K, d, wmax = sol.x
    return {"K": float(K), "deadzone_duty": float(d), "omega_max_rad_s": float(wmax)}


def static_curve(records, side):
    """Both directions' static fits, or None for a direction without staircase data."""
    pts = [p for r in records for p in plateaus(r, side)]
    pos = [(u, w) for u, w, _, _ in pts if u >= 0]
    neg = [(-u, -w) for u, w, _, _ in pts if u <= 0]
    return {"pos": fit_static(pos), "neg": fit_static(neg), "points": [(u, w) for u, w, _, _ in pts]}


def steps(rec, side):
    """Steps out of rest: (index, duty, t63 - t0, peak overshoot fraction, peak time, steady speed)."""
    u = rec.duty[side]
    w = rec.omega[side]
    out = []
    for _, _, a, b in plateaus(rec, side, min_s=4 * rec.dt):
        if u[a] == 0 or a == 0 or u[a - 1] != 0:
            continue
        seg = w[a:b + 1] * math.copysign(1.0, u[a])
        t = rec.t[a:b + 1] - rec.t[a - 1]
        if seg.size < 10:
            continue
        w_ss = float(np.mean(seg[seg.size // 2:]))
        if w_ss <= 0:
            continue
        above = np.nonzero(seg >= 0.632 * w_ss)[0]
        if above.size == 0:
            continue
        i = int(above[0])
        # interpolate the crossing between samples i-1 and i
        t63 = float(t[i]) if i == 0 else float(np.interp(0.632 * w_ss, seg[i - 1:i + 1], t[i - 1:i + 1]))
        peak = int(np.argmax(seg))
        out.append((a, float(u[a]), t63, max(0.0, float(seg[peak]) / w_ss - 1.0), float(t[peak]), w_ss))
    return out


def _initial(records, side, order, static):
    st = [s for r in records for s in steps(r, side)]
    dz = None
    K = None
    wmax = None
    curves = [c for c in (static["pos"], static["neg"]) if c] if static else []
    if curves:
        dz = float(np.mean([c["deadzone_duty"] for c in curves]))
        K = float(np.mean([c["K"] for c in curves]))
        wmax = float(np.mean([c["omega_max_rad_s"] for c in curves]))
    if not st and not curves:
        raise DdrError("no step out of rest and no duty plateaus for side %s: record a step or staircase "
                       "experiment (ddr sim bench-motor step)" % side)
    if st and K is None:
        # two amplitudes give gain and dead-zone: w = K (|u| - d)
        uu = np.array([abs(s[1]) for s in st])
        ww = np.array([s[5] for s in st])
        if np.ptp(uu) > 0:
            K, c = np.polyfit(uu, ww, 1)
            dz = max(0.0, float(-c / K))
        else:
            dz = 0.0
            K = float(np.mean(ww / uu))
        wmax = float(ww.max()) * 1.5
    tau = float(np.median([s[2] for s in st])) if st else 0.1
    p = {"order": order, "K": float(K), "tau_s": max(tau, 1e-3), "deadzone_duty": float(dz),
         "omega_max_rad_s": float(wmax)}
    if order == 2:
        mp = float(np.median([s[3] for s in st])) if st else 0.05
        mp = min(max(mp, 1e-3), 0.9)
        zeta = -math.log(mp) / math.sqrt(math.pi ** 2 + math.log(mp) ** 2)
        tp = float(np.median([s[4] for s in st])) if st else 0.2
        p["zeta"] = zeta
        p["wn"] = math.pi / (max(tp, 1e-3) * math.sqrt(1.0 - zeta * zeta))
    return p, st


def refine(records, side, p0, window):
    """Least squares of the simulated speed against the logged one over whole records."""
    names = ["K", "tau_s", "deadzone_duty", "omega_max_rad_s"] if p0["order"] == 1 else \
        ["K", "zeta", "wn", "deadzone_duty", "omega_max_rad_s"]
    lo = {k: v[0] for k, v in MODEL_LIMITS.items()}  # the sane ranges every model file is held to
    hi = {k: v[1] for k, v in MODEL_LIMITS.items()}

    def params(x):
        p = dict(p0)
        p.update(zip(names, (float(v) for v in x)))
        return p

    def resid(x):
        p = params(x)
        return np.concatenate([hwmodel.simulate(p, r.duty[side], r.dt, window) - r.omega[side] for r in records])

    x0 = [min(max(p0[n], lo[n] * 1.001), hi[n] * 0.999) for n in names]
    sol = optimize.least_squares(resid, x0, bounds=([lo[n] for n in names], [hi[n] for n in names]),
                                 x_scale="jac")
    p = params(sol.x)
    if p["order"] == 2:
        p["tau_s"] = 2.0 * p["zeta"] / p["wn"]  # a first-order equivalent, for the tuning rules that want one
    return p


def fit_on(p, rec, side, window):
    return hwmodel.fit_percent(rec.omega[side], hwmodel.simulate(p, rec.duty[side], rec.dt, window))


def identify_side(records, side, order, window):
    static = static_curve(records, side)
    orders = (1, 2) if order == "auto" else (int(order),)
    best = None
    for o in orders:
        p0, st = _initial(records, side, o, static)
        p = refine(records, side, p0, window)
        fits = [fit_on(p, r, side, window) for r in records]
        score = float(np.mean(fits))
        # order 2 must earn its two extra parameters: a fifth less misfit (100 - fit) than order 1
        if best is None or (100.0 - score) < 0.8 * (100.0 - best[2]):
            best = (p, st, score, fits)
    p, st, score, fits = best
    p["fit_percent"] = round(score, 2)
    return {"model": p, "steps": st, "static": static, "fits": fits}


def cross_validate(records, side, order, window):
    """Each record's own model on every record: rows = model from record i, columns = record j."""
    if len(records) < 2:
        return None
    table = []
    for r in records:
        try:
            p = identify_side([r], side, order, window)["model"]
        except DdrError:  # this log alone does not identify the motor (e.g. all below the dead-zone)
            table.append(None)
            continue
        table.append([round(fit_on(p, q, side, window), 2) for q in records])
    return table


def ma_noise(records, side, cpr, windows=(1, 2, 5, 10)):
    """Standard deviation of the speed from counts (M-method over n ticks) on steady plateaus, per window n."""
    out = {}
    for n in windows:
        devs = []
        for r in records:
            if r.counts is None:
                continue
            c = r.counts[side]
            for u, _, a, b in plateaus(r, side):
                if u == 0 or b - a < 4 * n + 4:
                    continue
                half = a + (b - a) // 2
                seg = c[half:b + 1]
                w = (seg[n:] - seg[:-n]) * (2.0 * math.pi / cpr) / (n * r.dt)
                devs.append(w - w.mean())
        if devs:
            out[n] = float(np.std(np.concatenate(devs)))
    return out


def coupling(records, side):
    """From runs where only the other wheel is driven: this wheel's steady speed as a fraction of the other's,
    averaged over the other's plateaus (0 = no coupling; the noise floor shows as a few 0.001)."""
    other = "r" if side == "l" else "l"
    ratios = []
    for r in records:
        if not (np.all(r.duty[side] == 0) and np.any(r.duty[other] != 0)):
            continue
        for u, w_other, a, b in plateaus(r, other):
            if u == 0 or abs(w_other) < 1.0:
                continue
            half = a + (b - a) // 2
            ratios.append(float(np.mean(r.omega[side][half:b + 1])) / w_other)
    return float(np.mean(ratios)) if ratios else None


WINDOW_MAX = 50  # ticks: the firmware's ma_window range is 1 to 50 (slave/config.py)
CPR_TOLERANCE = 1.25  # --cpr and what the logs' counts and speeds give may differ by this factor at most


def check_window(records, window):
    """The moving average must be shorter than a plateau (PLATEAU_MIN_S), whose steady speed sysid reads: a longer
    one smears every step (--window 100000 fitted 1.6 %)."""
    dt = max(r.dt for r in records)
    most = min(WINDOW_MAX, int(PLATEAU_MIN_S / dt - 1e-9))
    if window > most:
        raise DdrError("--window %d ticks is %.3g s at these logs' %.3g ms ticks: the moving average must be shorter "
                       "than the %g s plateaus the speed is read on, at most %d ticks here (the firmware's is 2)"
                       % (window, window * dt, dt * 1e3, PLATEAU_MIN_S, most))


def implied_cpr(records, side):
    """Counts per revolution as the logs' counts and speeds give them (counts moved over angle turned); None without
    count columns or under one revolution turned."""
    counts = angle = 0.0
    for r in records:
        if r.counts is not None:
            counts += float(np.abs(np.diff(r.counts[side])).sum())
            angle += float((np.abs(r.omega[side][1:]) * np.diff(r.t)).sum())
    return counts * 2.0 * math.pi / angle if angle > 2.0 * math.pi and counts > 0 else None


def check_cpr(records, side, cpr):
    implied = implied_cpr(records, side)
    if implied is not None and not 1.0 / CPR_TOLERANCE <= cpr / implied <= CPR_TOLERANCE:
        raise DdrError("--cpr %d counts per revolution disagrees with the logs: their counts and speeds give %.0f on "
                       "side %s (390 per x1 decode mode on this robot's encoders)" % (cpr, implied, side))


def identify(paths, sides=("l", "r"), order="auto", window=2, cpr=390, progress=None):
    """window: the moving average (ticks) the logged speed went through, the firmware's default being 2; 0 for a
    raw speed signal. progress(done, total, what) is called as each side's steps finish."""
    records = [read_csv(p) for p in paths]
    check_window(records, window)
    result = {"datasets": [r.name for r in records], "window": window, "sides": {}}
    drivens = {}
    for side in sides:
        driven = [r for r in records if np.any(r.duty[side] != 0)]
        if not driven:
            raise DdrError("no log drives side %s (all its duties are zero)" % side)
        check_cpr(driven, side, cpr)
        drivens[side] = driven
    for i, side in enumerate(sides):
        driven = drivens[side]
        res = identify_side(driven, side, order, window)
        bad = limits_error(res["model"])
        if bad:
            raise DdrError("side %s: the fitted model's %s: are these a motor's bench logs (ddr bench-motor)?"
                           % (side, bad))
        if progress:
            progress(2 * i + 1, 2 * len(sides), "side %s fitted" % side)
        res["cross_validation"] = cross_validate(driven, side, order, window)
        res["ma_noise_rad_s"] = ma_noise(driven, side, cpr)
        res["coupling_fraction"] = coupling(records, side)
        res["records"] = driven
        res["datasets"] = [r.name for r in driven]  # what fits and cross_validation are on: the logs driving this side
        result["sides"][side] = res
        if progress:
            progress(2 * i + 2, 2 * len(sides), "side %s cross-validated" % side)
    return result


def model_json(result):
    doc = {}
    for side, res in result["sides"].items():
        m = dict(res["model"])
        doc[side] = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in m.items()}
    doc["identified_from"] = result["datasets"]
    return doc
