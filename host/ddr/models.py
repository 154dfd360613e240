# Motor-model and gains JSON files (BRIEF section 7): reading with clear errors, writing, and their conventions.
#
# Model: per side "l"/"r": order (1 or 2), K (rad/s per duty, on the dead-zoned duty), tau_s (and zeta, wn for order
# 2), deadzone_duty (0 for |u| <= d, u - d*sign(u) beyond, after clipping to +-1023), omega_max_rad_s (output clip),
# fit_percent. Gains: per side kp, ki, awc_gain (floats) and the integers x 10^4 the slave's SET_GAINS carries.
import json
import math

from ddr.errors import DdrError
from sim.plant import limits_error

MODEL_KEYS = ("order", "K", "tau_s", "deadzone_duty", "omega_max_rad_s")
GAIN_KEYS = ("kp", "ki", "awc_gain")
SCALE = 10000


def _read(path, what):
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        raise DdrError("%s file not found: %s" % (what, path)) from None
    except (OSError, ValueError) as exc:
        raise DdrError("cannot read %s file %s: %s" % (what, path, exc)) from None


def check_side(side, m):
    if not isinstance(m, dict):
        raise DdrError("motor model side %s must be an object with %s" % (side, ", ".join(MODEL_KEYS)))
    for k in MODEL_KEYS:
        if k not in m:
            raise DdrError("motor model side %s lacks %s" % (side, k))
    for k in MODEL_KEYS + (("zeta", "wn") if m.get("order") == 2 else ()):
        if k in m and (isinstance(m[k], bool) or not isinstance(m[k], (int, float)) or not math.isfinite(m[k])):
            raise DdrError("motor model side %s: %s must be a finite number" % (side, k))
    if m["order"] not in (1, 2):
        raise DdrError("motor model side %s: order must be 1 or 2" % side)
    if m["order"] == 2 and not ("zeta" in m and "wn" in m):
        raise DdrError("motor model side %s: order 2 needs zeta and wn" % side)
    for k in ("K", "tau_s", "omega_max_rad_s") + (("zeta", "wn") if m["order"] == 2 else ()):
        if not m[k] > 0:
            raise DdrError("motor model side %s: %s must be > 0" % (side, k))
    if not 0 <= m["deadzone_duty"] < 1023:
        raise DdrError("motor model side %s: deadzone_duty must be 0 to 1022" % side)
    bad = limits_error(m)  # the sane ranges the simulator, sysid and tune share (sim/plant.py)
    if bad:
        raise DdrError("motor model side %s: %s, beyond any motor this robot drives" % (side, bad))


def load_model(path):
    """{"l": params, "r": params} as the simulator takes them."""
    doc = _read(path, "motor model")
    if not isinstance(doc, dict) or "l" not in doc or "r" not in doc:
        raise DdrError("motor model %s needs sides \"l\" and \"r\"" % path)
    for side in ("l", "r"):
        check_side(side, doc[side])
    return {"l": doc["l"], "r": doc["r"]}


def write_json(path, doc):
    """The file format of models and gains (OSError on failure: ddr.outputs.write_all names the output)."""
    with open(path, "w") as f:
        json.dump(doc, f, indent=2, sort_keys=True)
        f.write("\n")


def save_json(path, doc):
    try:
        write_json(path, doc)
    except OSError as exc:
        raise DdrError("cannot write %s: %s" % (path, exc.strerror)) from None


def gains_e4(g):
    return [int(round(g[k] * SCALE)) for k in GAIN_KEYS]


def load_gains(path):
    """{"gains_l": {...}, "gains_r": {...}} as the firmware's config takes them."""
    doc = _read(path, "gains")
    out = {}
    for side in ("l", "r"):
        g = doc.get(side) if isinstance(doc, dict) else None
        if not isinstance(g, dict) or any(k not in g for k in GAIN_KEYS):
            raise DdrError("gains file %s: side %s needs %s" % (path, side, ", ".join(GAIN_KEYS)))
        if any(isinstance(g[k], bool) or not isinstance(g[k], (int, float)) or not 0 <= g[k] < (1 << 30) / SCALE
               for k in GAIN_KEYS):
            raise DdrError("gains file %s: side %s has a gain out of range" % (path, side))
        out["gains_" + side] = {k: float(g[k]) for k in GAIN_KEYS}
    return out
