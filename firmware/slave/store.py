# The slave's persisted configuration and gains: a versioned, checksummed JSON file, replaced atomically.
#
# Gains are kept as the integers the wire carries (x 10^-4), so a read-back is bit-exact on any float precision.
# A missing, unreadable, corrupt or foreign file means defaults plus an error flag: never a crash, never a guess.
import json

from common.frame import crc16

try:
    from micropython import const
except ImportError:  # CPython: const is the identity
    def const(x):  # type: ignore[misc]
        return x

_VERSION = const(1)
_SCALE = const(10000)  # gains on the wire and on disk: value * 10^4 as an integer


def canonical(obj):
    """JSON text with sorted keys, identical under CPython and MicroPython (whose json has no sort_keys)."""
    if isinstance(obj, dict):
        return "{" + ",".join(json.dumps(k) + ":" + canonical(obj[k]) for k in sorted(obj)) + "}"
    if isinstance(obj, (list, tuple)):
        return "[" + ",".join(canonical(v) for v in obj) + "]"
    return json.dumps(obj)


def gains_to_e4(g):
    return [int(round(g["kp"] * _SCALE)), int(round(g["ki"] * _SCALE)), int(round(g["awc_gain"] * _SCALE))]


def gains_from_e4(e4):
    return {"kp": e4[0] / _SCALE, "ki": e4[1] / _SCALE, "awc_gain": e4[2] / _SCALE}


class Store:
    def __init__(self, fs, path):
        self._fs = fs  # the os module (board and host), or anything with rename and remove
        self.path = path

    def load(self):
        """(settings, ok): settings = {"config": overrides, "gains_e4": {"l": [...], "r": [...]}} or None.
        A valid temporary file stands in when power failed between removing the old file and renaming."""
        body, ok = self._read(self.path)
        if not ok:
            tmp, tmp_ok = self._read(self.path + ".tmp")
            if tmp_ok:
                return tmp, True
        return body, ok

    def _read(self, path):
        try:
            with open(path) as f:
                doc = json.loads(f.read())
            body = doc["body"]
            if doc["version"] != _VERSION or doc["check"] != crc16(canonical(body).encode()):
                return None, False
            for side in "lr":
                e4 = body["gains_e4"][side]
                if len(e4) != 3 or not all(isinstance(v, int) and 0 <= v <= 0x3FFFFFFF for v in e4):
                    return None, False
            if not isinstance(body["config"], dict):
                return None, False
            return body, True
        except Exception:  # whatever is wrong with the file (even nesting deep enough to exhaust the stack)
            return None, False

    def save(self, config, gains_e4):
        body = {"config": config, "gains_e4": gains_e4}
        text = canonical({"version": _VERSION, "check": crc16(canonical(body).encode()), "body": body})
        tmp = self.path + ".tmp"
        with open(tmp, "w") as f:
            f.write(text)
        try:
            self._fs.remove(self.path)  # MicroPython's rename does not replace an existing file on every port
        except OSError:
            pass
        self._fs.rename(tmp, self.path)
