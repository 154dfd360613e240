# A board's one CPU: what each firmware path costs in ESP8266 microseconds, and the account of where time went.
#
# The costs come from sim/cpu_costs.json, which `ddr bench --calibrate` writes: every path timed under the
# MicroPython unix port against reference loops whose ESP8266 times are published, then scaled (docs/cpu.md has the
# sources, the factors and their uncertainty). "central" is the best estimate, "pessimistic" the slow end; `factor`
# scales either (1.0: as calibrated). The simulator charges these to the main loop or to the scheduled callbacks.
import json
import os

COSTS_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cpu_costs.json")
ENDS = ("central", "pessimistic")


def load_table(path=COSTS_FILE):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as exc:
        raise ValueError("CPU cost table %s unreadable (%s): run `ddr bench --calibrate`" % (path, exc))


def board_costs(end="central", factor=1.0, table=None):
    """{path: board us} at one end of the calibration's range, times `factor`."""
    if end not in ENDS:
        raise ValueError("CPU cost end must be central or pessimistic")
    if not factor > 0:
        raise ValueError("CPU cost factor must be > 0")
    table = table if table is not None else load_table()
    return {k: v * factor for k, v in table["board_us"][end].items()}


class CpuAccount:
    """Where one board's CPU time went: main-loop work per path, callback time, and the elapsed time."""

    def __init__(self, costs):
        self.costs = costs
        self.main_us = {}  # path -> board us charged to the main loop (idle polling left out)
        self.passes = 0  # main-loop passes, executed or fast-forwarded
        self.polled = 0  # passes in which the simulator ran the firmware's poll()
        self.t0 = 0.0

    def charge(self, path, n=1):
        """Board us of `n` runs of `path`, booked as work."""
        us = self.costs[path] * n
        self.main_us[path] = self.main_us.get(path, 0.0) + us
        return us

    def reset(self, t_us):
        self.main_us = {}
        self.passes = 0
        self.polled = 0
        self.t0 = t_us

    def main_load_us(self):
        return sum(self.main_us.values())
