# The CPU calibration: firmware paths timed under the MicroPython unix port, scaled to ESP8266 microseconds by
# reference loops whose ESP8266 times are published; writes the table the simulator charges (sim/cpu_costs.json).
#
# Reference: shaoziyang/micropython_benchmarks, directory 1.9.4-479: ESP8266 at 80 MHz, MicroPython 1.9.4, seconds
# per 10^6 iterations of `s = a OP b` on locals. The port runs at 160 MHz (boot.py: machine.freq(160000000)); the
# speed-up of 160 over 80 MHz is taken as 1.8 (central) and 1.6 (pessimistic): flash-cache misses keep it under 2.
# The 64-bit unix port boxes floats (the ESP8266 does not), so its float loops are relatively slower than its int
# loops: each path is scaled by the loops of its own kind. docs/cpu.md has the table and the uncertainty.
import hashlib
import json
import math
from pathlib import Path

from ddr.bench import run_upy

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "sim" / "cpu_costs.json"
ESP8266_80MHZ_S = {"int_add": 15.55, "float_add": 18.34, "int_mul": 17.96, "float_mul": 18.92, "int_div": 16.96,
                   "float_div": 21.46}
SPEEDUP_160 = {"central": 1.8, "pessimistic": 1.6}
# float arithmetic dominates: scaled by the float loops (the slave's control tick, the master's position loop for
# each controller; the master's idle tick is link checks and counters, like the frame paths: int)
FLOAT_PATHS = ("tick", "master_tick_p", "master_tick_pd", "master_tick_pursuit", "master_tick_kanayama")
# Not measurable off the board: a settings write (LittleFS on the ESP8266's SPI flash: a 4 KB sector erase is
# typically 30-50 ms; the write and the rename add a few ms). No callback runs meanwhile (flash cache off).
STORE_SAVE_US = {"central": 40000.0, "pessimistic": 80000.0}
# Not measurable off the board either: the wire time of one OLED half page (master/oled.py's I2cPages.show, SoftI2C
# at 400 kHz): two transactions, the address and 7 command bytes, the address and 65 data bytes (the control byte and
# 64), 74 bytes of 9 bits (8 and the ACK) = 666 bit times, 1.67 ms at 400 kHz. SoftI2C bit-bangs it in C with a 1 us
# half-bit delay (500000 / freq, an integer) plus the GPIO writes around it: the effective rates a whole page (1242
# bit times) was assumed at, ~365 kHz (3.4 ms, START/STOP and the byte loop included) central and ~250 kHz (5.0 ms)
# pessimistic, give 1.82 and 2.68 ms. No callback runs meanwhile (the C loop never returns to the VM).
OLED_PAGE_I2C_US = {"central": 1820.0, "pessimistic": 2680.0}
# The wire time of setting the panel up again after a failed transfer (oled.I2cPages.reinit): the driver's 27
# initialisation commands and the 6 of its show() as single-command writes (address + 2 bytes each), page 0's 128
# bytes (with the address and control bytes), the 5-byte 64-row stream (with its address): 235 bytes of 9 bits,
# 2,115 bit times at the same effective rates. Charged whole even for an attempt that fails at its first byte.
OLED_INIT_I2C_US = {"central": 5800.0, "pessimistic": 8460.0}
HEAPSIZE = "320k"


def firmware_digest(root=ROOT):
    """A digest of every firmware source the calibrated paths run (the slave's, the master's, the shared protocol):
    the table is stale when one changes."""
    h = hashlib.sha256()
    for f in sorted((root / "firmware").rglob("*.py")):
        if f.parent.name in ("slave", "master", "common"):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes().replace(b"\r\n", b"\n"))  # (a checkout that converts line endings: the same code)
    return h.hexdigest()[:16]


def factors(ref_us):
    """{kind: {end: board us per unix-port us}} from the reference loops timed on this machine."""
    out = {}
    for kind in ("int", "float"):
        ratios = [ESP8266_80MHZ_S[k] / ref_us[k] for k in ESP8266_80MHZ_S if k.startswith(kind)]
        geo = math.exp(sum(math.log(r) for r in ratios) / len(ratios))
        out[kind] = {"central": geo / SPEEDUP_160["central"], "pessimistic": max(ratios) / SPEEDUP_160["pessimistic"]}
    return out


def _board(unix, f, end, path_of=lambda k: k):
    """{key: board us} at one end; path_of(key) is the path whose kind scales it."""
    return {k: round(max(us, 0.0) * f["float" if path_of(k) in FLOAT_PATHS else "int"][end], 1)
            for k, us in sorted(unix.items())}


def table(measured):
    ref, unix = measured["ref_us"], measured["unix_us"]
    detail = measured.get("detail_us", {})
    f = factors(ref)
    board = {}
    for end in ("central", "pessimistic"):
        costs = _board(unix, f, end)
        costs["store_save"] = STORE_SAVE_US[end]
        costs["master_oled_i2c"] = OLED_PAGE_I2C_US[end]
        costs["master_oled_init_i2c"] = OLED_INIT_I2C_US[end]
        board[end] = costs
    return {
        "about": "ESP8266 (160 MHz) microseconds per firmware path, the slave's and the master's (master_*); written "
                 "by `ddr bench --calibrate`, see docs/cpu.md",
        "firmware_digest": firmware_digest(),
        "reference_esp8266_80mhz_s_per_million": ESP8266_80MHZ_S,
        "reference_unix_us": {k: round(v, 5) for k, v in ref.items()},
        "factor": {k: {e: round(v, 1) for e, v in d.items()} for k, d in f.items()},
        "unix_us": {k: round(v, 3) for k, v in sorted(unix.items())},
        "board_us": board,
        # what a path's figure was taken from, not charged: the master's tick on each drive it is timed on (its
        # master_tick_<controller> is the dearer)
        "detail_board_us": {end: _board(detail, f, end, lambda k: k.rsplit("_", 1)[0])
                            for end in ("central", "pessimistic")},
    }


def measure(runs=9):
    """The unix-port timings, the median of `runs` runs of the benchmark script per figure (a busy machine slows
    single runs; the ratio to the reference loops of the same run is what counts, so runs are scaled one by one)."""
    # a modest heap, as the board's: in a big one, code that allocates (floats, frames) measures slower and varies
    tables = [table(json.loads(run_upy("bench_cpu_upy.py", "CPU calibration", HEAPSIZE))) for _ in range(runs)]
    out = tables[0]
    for key in ("board_us", "detail_board_us"):
        for end in ("central", "pessimistic"):
            for path in out[key][end]:
                vals = sorted(t[key][end][path] for t in tables)
                out[key][end][path] = vals[len(vals) // 2]
    return out


# The link's rates (docs/cpu.md): the master ticks at 50 Hz, sends SET_SPEED in every tick and HEARTBEAT at 5 Hz;
# the slave sends TELEMETRY at 50 Hz, HEARTBEAT at 5 Hz and LINK_STATS at 1 Hz.
MASTER_TICK_HZ = 50
MASTER_TX_HZ = (("SET_SPEED", 50), ("HEARTBEAT", 5))
MASTER_RX_HZ = (("TELEMETRY", 50), ("HEARTBEAT", 5), ("LINK_STATS", 1))


def master_load(costs, controller="pursuit", telemetry_bytes=None):
    """Board us per second the master's main loop works at the link's rates, by item, and their total, from
    {path: board us} (one end of the table): the tick of a goal's drive with `controller`, the frames it writes,
    and each frame it receives (its bytes at rx_byte, then its handling; LINK_STATS charged as the simulator charges
    it, master_rx_ACK). telemetry_bytes: TELEMETRY's wire length (None: the protocol's). Idle passes, and the
    passes' own overhead, are left out, as the simulator leaves them out of the load."""
    from common import messages as M

    e = M.Encoder()
    out = {"tick (%s), %d Hz" % (controller, MASTER_TICK_HZ): MASTER_TICK_HZ * costs["master_tick_" + controller]}
    for name, hz in MASTER_TX_HZ:
        out["tx %s, %d Hz" % (name, hz)] = hz * costs["master_tx_" + name]
    for name, hz in MASTER_RX_HZ:
        msg_id = getattr(M, name)
        n = len(e.encode(msg_id, (0,) * len(M.FORMATS[msg_id][1:])))
        if name == "TELEMETRY" and telemetry_bytes:
            n = telemetry_bytes
        path = "master_rx_" + name if "master_rx_" + name in costs else "master_rx_ACK"
        out["rx %s (%d bytes), %d Hz" % (name, n, hz)] = hz * (n * costs["rx_byte"] + costs[path])
    out["total"] = sum(out.values())
    return out


def keep_slave(result, existing):
    """`result` (a fresh calibration) with the slave's paths of `existing` (the table on record) kept: the
    master's figures from this machine, the slave's from the machine its budget was established on. The same
    calibration on different machines has put the slave's int paths 1.3-1.7x apart (docs/cpu.md, "Calibration
    across machines"), so a master-only change must not move the slave's budget."""
    out = dict(result)
    out["board_us"] = {}
    for end in ("central", "pessimistic"):
        b = dict(result["board_us"][end])
        for k, v in existing["board_us"][end].items():
            if not k.startswith("master_"):
                b[k] = v
        out["board_us"][end] = dict(sorted(b.items()))
    out["unix_us_this_machine"] = dict(result["unix_us"])
    unix = dict(result["unix_us"])
    for k, v in existing["unix_us"].items():
        if not k.startswith("master_"):
            unix[k] = v
    out["unix_us"] = dict(sorted(unix.items()))
    out["slave_basis"] = existing.get("slave_basis") or {
        "factor": existing["factor"], "reference_unix_us": existing["reference_unix_us"],
        "firmware_digest": existing["firmware_digest"]}
    out["slave_basis"]["about"] = (
        "The slave's paths (all but master_*) are those of an earlier calibration (these factors and reference "
        "loops, at this firmware digest); the master's were timed with the factors above. docs/cpu.md, "
        "'Calibration across machines'.")
    return out


def write(result, path=TABLE):
    Path(path).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    return path
