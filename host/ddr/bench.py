# `ddr bench`: the performance figures of BRIEF section 8, measured on this machine (wall time: benchmarks only).
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from ddr.errors import DdrError

ROOT = Path(__file__).resolve().parents[2]
SIM_SECONDS = 10.0


def sim_realtime_factor(seconds=SIM_SECONDS):
    """Simulated seconds per wall second: both wheels at 45 rad/s under the velocity loop, edge-level encoders
    through the IRQ model, default decode mode."""
    from sim.slave_sim import SlaveSim

    best = 0.0
    for _ in range(3):
        sim = SlaveSim()
        t0 = time.perf_counter()
        sim.run(seconds, lambda t: (45.0, 44.0))
        wall = time.perf_counter() - t0
        best = max(best, seconds / wall)
    return best, sim.irq.offered / seconds


def micropython():
    here = Path(sys.executable).parent / "micropython"
    path = str(here) if here.exists() else shutil.which("micropython")
    if path is None:
        raise DdrError("micropython (the unix port) is not installed: run `make`")
    return path


def handler_costs():
    """{(mode, path): (handler_ns, empty_call_ns, ratio)} from the unix port."""
    env = dict(os.environ, MICROPYPATH="%s:%s" % (ROOT / "firmware", ROOT))
    p = subprocess.run([micropython(), str(Path(__file__).with_name("bench_handler_upy.py"))], env=env,
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise DdrError("handler benchmark failed under micropython: " + (p.stderr.strip().splitlines() or ["?"])[-1])
    out = {}
    for line in p.stdout.splitlines():
        mode, path, h, e, r = line.split()
        out[(int(mode), path)] = (float(h), float(e), float(r))
    return out


def run_all(progress=None):
    from slave import config

    rtf, irq_rate = sim_realtime_factor()
    if progress:
        progress(1, 2)
    costs = handler_costs()
    if progress:
        progress(2, 2)
    mode = config.DEFAULTS["decode"]
    result = {
        "sim_realtime_factor": round(rtf, 1),
        "sim_irq_edges_per_s": round(irq_rate),
        "encoder_handler_cost_ratio": costs[(mode, "channels")][2],
        "encoder_handler_cost_ratio_hinted": costs[(mode, "hinted")][2],
        "encoder_handler_ns": costs[(mode, "channels")][0],
        "empty_call_ns": costs[(mode, "channels")][1],
        "default_decode_mode": mode,
    }
    for (m, path), (_, _, ratio) in sorted(costs.items()):
        result["encoder_handler_cost_ratio_x%d_%s" % (m, path)] = ratio
    return result
