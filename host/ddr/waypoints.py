# Waypoint CSV files: a header naming x_m, y_m (and optionally v_m_s), then one waypoint a row; checked line by line.
import math

import numpy as np

from ddr.errors import DdrError

REQUIRED = ("x_m", "y_m")
OPTIONAL = ("v_m_s",)
MAX_POINTS = 2000


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _number(text, column, where):
    try:
        v = float(text)
    except ValueError:
        raise DdrError("%s: %s %r is not a number" % (where, column, text)) from None
    if not math.isfinite(v):
        raise DdrError("%s: %s is %s, not a finite number" % (where, column, text))
    return v


def top_speed(w_max_rad_s=None):
    """(the robot's top speed in m/s, the smaller wheel radius in m, w_max in rad/s): the master's configured robot,
    with w_max_rad_s (rad/s) in place of its wheel-speed bound when given."""
    from master import config

    cfg = config.defaults()
    radius = min(cfg["wheel_radius_l_m"], cfg["wheel_radius_r_m"])
    w_max = cfg["w_max_rad_s"] if w_max_rad_s is None else w_max_rad_s
    return radius * w_max, radius, w_max


def load_waypoints(path, w_max_rad_s=None):
    """(xy as an N x 2 float array in m, speeds in m/s as an N array or None when the file has no v_m_s column).
    A speed above the robot's top speed (top_speed(w_max_rad_s)) is refused."""
    v_top, radius, w_max = top_speed(w_max_rad_s)
    try:
        with open(path, encoding="utf-8-sig") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise DdrError("waypoints %s: cannot read it (%s)" % (path, e.strerror or e)) from None
    except UnicodeDecodeError:
        raise DdrError("waypoints %s: not a text file (UTF-8 CSV expected)" % path) from None
    header = None
    rows = []  # [x, y] or [x, y, v] per waypoint
    for n, line in enumerate(lines, 1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        where = "waypoints %s line %d" % (path, n)
        fields = [c.strip() for c in text.split(",")]
        if header is None:
            header = fields
            _check_header(header, where)
            continue
        if len(fields) != len(header):
            raise DdrError("%s: %d fields, the header has %d (%s)" % (
                where, len(fields), len(header), ",".join(header)))
        row = [_number(v, c, where) for c, v in zip(header, fields)]
        if "v_m_s" in header and row[header.index("v_m_s")] <= 0:
            raise DdrError("%s: v_m_s must be > 0, got %s" % (where, fields[header.index("v_m_s")]))
        if "v_m_s" in header and row[header.index("v_m_s")] > v_top + 1e-9:
            raise DdrError("%s: v_m_s %s is above the robot's top speed, %.3g m/s (wheel radius %g m x w_max %g rad/s)"
                           % (where, fields[header.index("v_m_s")], v_top, radius, w_max))
        xy = [row[header.index("x_m")], row[header.index("y_m")]]
        if rows and xy == rows[-1][:2]:
            raise DdrError("%s: the same point as the waypoint before it (%g, %g); remove one" % (where, *xy))
        if len(rows) == MAX_POINTS:
            raise DdrError("%s: more than %d waypoints; thin the path" % (where, MAX_POINTS))
        rows.append(xy + ([row[header.index("v_m_s")]] if "v_m_s" in header else []))
    if header is None:
        raise DdrError("waypoints %s: empty (or only comments); expected a header row x_m,y_m[,v_m_s] and at least "
                       "2 waypoints" % path)
    if len(rows) < 2:
        raise DdrError("waypoints %s: %d waypoint%s, at least 2 needed" % (
            path, len(rows), "" if len(rows) == 1 else "s"))
    data = np.array(rows, dtype=float)
    return data[:, :2].copy(), (data[:, 2].copy() if data.shape[1] > 2 else None)


def _check_header(header, where):
    unknown = [c for c in header if c not in REQUIRED + OPTIONAL]
    if unknown and _is_number(header[0]):
        raise DdrError("%s: no header row; the first row must name the columns, e.g. x_m,y_m" % where)
    if unknown:
        raise DdrError("%s: unknown column%s %s; allowed: x_m, y_m, v_m_s" % (
            where, "" if len(unknown) == 1 else "s", ", ".join(repr(c) for c in unknown)))
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise DdrError("%s: column %s appears twice" % (where, dup[0]))
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise DdrError("%s: header lacks %s (columns x_m,y_m required, v_m_s optional)" % (
            where, " and ".join(missing)))
