# `ddr bench`: the performance figures of BRIEF section 8. The simulator speed and the unix-port costs are wall
# time on this machine (benchmarks only); the CPU budget figures are board time from the calibration table.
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


def robot_realtime_factor(seconds=SIM_SECONDS):
    """Simulated seconds per wall second of the whole robot: both boards' firmware, each on its CPU model, the
    UART both ways, edge-level encoders through the IRQ model, the master following circles at the wheel bound."""
    from master import node as node_mod
    from master import paths
    from sim.robot_sim import RobotSim

    best = 0.0
    for _ in range(3):
        sim = RobotSim()
        sim.run(3.0, until=lambda s: s.node.mode == node_mod.IDLE)
        sim.node.arm()
        sim.run(1.0, until=lambda s: s.node.mode == node_mod.ARMED)
        sim.node.go(sim.node.planner.curve(sim.node.pose(), paths.circle(0.5, laps=10.0), "circle"))
        t0 = time.perf_counter()
        sim.run(seconds)
        wall = time.perf_counter() - t0
        best = max(best, seconds / wall)
    return best


def micropython():
    here = Path(sys.executable).parent / "micropython"
    path = str(here) if here.exists() else shutil.which("micropython")
    if path is None:
        raise DdrError("micropython (the unix port) is not installed: run `make`")
    return path


def run_upy(script, what, heapsize=None):
    """Stdout of one of this package's MicroPython benchmark scripts, run on the firmware's sources."""
    env = dict(os.environ, MICROPYPATH="%s:%s" % (ROOT / "firmware", ROOT))
    heap = ["-X", "heapsize=%s" % heapsize] if heapsize else []
    p = subprocess.run([micropython()] + heap + [str(Path(__file__).with_name(script))], env=env,
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        last = ((p.stdout + p.stderr).strip().splitlines() or ["?"])[-1]
        raise DdrError("%s benchmark failed under micropython: %s" % (what, last))
    return p.stdout


def handler_costs():
    """{(mode, path): (handler_ns, empty_call_ns, ratio)} from the unix port."""
    out = {}
    for line in run_upy("bench_handler_upy.py", "handler").splitlines():
        mode, path, h, e, r = line.split()
        out[(int(mode), path)] = (float(h), float(e), float(r))
    return out


def codec_us_per_frame_upy():
    return float(run_upy("bench_codec_upy.py", "codec").split()[-1])


def uart_utilisation(baud=115200):
    """Percent of each UART direction the planned traffic uses (10 bits a byte): slave to master TELEMETRY 50 Hz,
    HEARTBEAT 5 Hz, LINK_STATS 1 Hz; master to slave SET_SPEED 50 Hz, HEARTBEAT 5 Hz."""
    from common import messages as M

    e = M.Encoder()

    def size(msg_id):
        return len(e.encode(msg_id, (0,) * len(M.FORMATS[msg_id][1:])))

    up = 50 * size(M.TELEMETRY) + 5 * size(M.HEARTBEAT) + 1 * size(M.LINK_STATS)
    down = 50 * size(M.SET_SPEED) + 5 * size(M.HEARTBEAT)
    cap = baud / 10.0
    return 100.0 * up / cap, 100.0 * down / cap


def cpu_budget(seconds=3.0):
    """The slave at its rated top speed, both wheels, link at its rates, at both ends of the CPU calibration
    (board microseconds from sim/cpu_costs.json: deterministic, whatever this machine's speed)."""
    from sim import budget
    from slave import node

    top = node.RATED_TOP_SPEED_CRAD_S / 100.0
    out = {"rated_top_speed_rad_s": top}
    for end in ("central", "pessimistic"):
        r = budget.run(top, duration_s=seconds, cpu=end)
        tag = "" if end == "central" else "_pessimistic"
        out["cpu_load_percent_top_speed" + tag] = r["cpu_load_percent"]
        out["tick_overruns_top_speed" + tag] = r["tick_overruns"]
        out["tick_jitter_max_us_top_speed" + tag] = r["tick_jitter_max_us"]
        out["counts_lost_top_speed" + tag] = r["counts_lost"]
        out["telemetry_hz_top_speed" + tag] = r["telemetry_hz"]
    return out


def run_all(progress=None):
    from ddr import romfs
    from slave import config

    rtf, irq_rate = sim_realtime_factor()
    robot_rtf = robot_realtime_factor()
    if progress:
        progress(1, 4)
    costs = handler_costs()
    codec = codec_us_per_frame_upy()
    up, down = uart_utilisation()
    if progress:
        progress(2, 4)
    cpu = cpu_budget()
    if progress:
        progress(3, 4)
    ram = romfs.bench_figures("slave")
    master_ram = romfs.bench_figures("master")
    master = master_figures()
    if progress:
        progress(4, 4)
    mode = config.DEFAULTS["decode"]
    result = {
        "sim_realtime_factor": round(rtf, 1),
        "robot_sim_realtime_factor": round(robot_rtf, 1),
        "sim_irq_edges_per_s": round(irq_rate),
        "encoder_handler_cost_ratio": costs[(mode, "channels")][2],
        "encoder_handler_cost_ratio_hinted": costs[(mode, "hinted")][2],
        "encoder_handler_ns": costs[(mode, "channels")][0],
        "empty_call_ns": costs[(mode, "channels")][1],
        "default_decode_mode": mode,
        "codec_us_per_frame_upy": codec,
        "uart_utilisation_percent": round(max(up, down), 1),
        "uart_utilisation_slave_to_master_percent": round(up, 1),
        "uart_utilisation_master_to_slave_percent": round(down, 1),
    }
    for (m, path), (_, _, ratio) in sorted(costs.items()):
        result["encoder_handler_cost_ratio_x%d_%s" % (m, path)] = ratio
    result.update(cpu)
    result.update(ram)
    result.update({"master_" + k: v for k, v in master_ram.items()})
    result.update(master)
    return result


def master_figures():
    """The master with its host link (a client streaming POSE at 10 Hz, sending its heartbeats) and the OLED, the
    robot on a circle: CPU load at both ends of the calibration (board microseconds: deterministic), and the time
    from losing the controlling client to still wheels (simulated time)."""
    from ddr import netrun

    out = {}
    for end in ("central", "pessimistic"):
        r = netrun.master_load(end)
        tag = "" if end == "central" else "_pessimistic"
        out["master_cpu_load_percent_wifi_oled" + tag] = round(r["load_percent"], 1)
        out["master_tick_overruns_wifi_oled" + tag] = r["overruns"]
        out["master_tick_late_max_ms_wifi_oled" + tag] = round(r["tick_late_max_ms"], 2)
        out["master_oled_refreshes_per_s" + tag] = round(r["oled_refreshes_per_s"], 2)
    stop = netrun.stop_times()
    out["controller_closed_to_still_s"] = round(stop["closed"], 3)
    out["controller_silent_to_still_s"] = round(stop["silent"], 3)
    return out
