# A recorded run: one row per control tick, with the telemetry CSV columns of BRIEF section 7 plus ground truth.
import csv

import numpy as np

TELEMETRY_COLUMNS = ("t_s", "setpoint_l", "setpoint_r", "omega_l", "omega_r", "duty_l", "duty_r", "count_l", "count_r")
TRUTH_COLUMNS = ("omega_true_l", "omega_true_r")


class Trace:
    def __init__(self, columns=TELEMETRY_COLUMNS + TRUTH_COLUMNS, capacity=1024):
        self.columns = tuple(columns)
        self._data = np.zeros((capacity, len(self.columns)))
        self.n = 0

    def append(self, row):
        if self.n == self._data.shape[0]:
            self._data = np.concatenate([self._data, np.zeros_like(self._data)])
        self._data[self.n] = row
        self.n += 1

    def __getitem__(self, name):
        return self._data[: self.n, self.columns.index(name)]

    def write_csv(self, path):
        ints = {"duty_l", "duty_r", "count_l", "count_r"}
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            for row in self._data[: self.n]:
                w.writerow([int(v) if c in ints else "%.6g" % v for c, v in zip(self.columns, row)])
