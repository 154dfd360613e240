# A board's ROMFS image: staged from its manifest, built with `mpremote romfs build`, and measured on the unix port.
#
# On the FLASH_2M_ROMFS firmware the image is mounted at /rom at boot, with /rom and /rom/lib on sys.path, and its
# .mpy files execute in place from flash. The board still runs main.py (and boot.py) from its own filesystem, never
# from /rom, so those destinations are written beside the image, for `mpremote cp` (docs/memory.md).
import hashlib
import os
import runpy
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from ddr.errors import DdrError

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
BUILD = ROOT / "build" / "romfs"
UPY = ROOT / "tests" / "upy"  # the unix-port scripts, and board_fakes.py (the stand-ins for machine)
# ports/esp8266/boards/esp8266_2MiB_ROMFS.ld (ESP8266_GENERIC, variant FLASH_2M_ROMFS): FLASH_ROMFS org = 0x402b0000,
# len = 320K = 327,680 bytes, up to the filesystem at 0x40300000 (the header comment's "0x402c0000" is a typo).
PARTITION_BYTES = 320 * 1024
FS_FILES = ("main.py", "boot.py")  # the board runs these from its filesystem (ports/esp8266/main.c), never /rom
HEADER = b"\xd2\xcd\x31"  # a ROMFS image's first bytes (extmod/vfs_rom.c)
BOARD_ARCH = "xtensa"  # ports/esp8266/Makefile: MPY_CROSS_FLAGS += -march=xtensa
UNIX_ARCH = "x64"  # the unix port here; bytecode-only .mpy files are byte-identical whatever -march says
# The heap runs' interpreter: the venv's 64-bit unix port, or $DDR_MICROPYTHON, a 32-bit build configured like the
# ESP8266 port (tests/esp8266like/, docs/memory.md "A 32-bit build configured like the board"), whose figures are
# the board's own: no scale, and no boxed floats (REPR_C keeps them in the object).
BOARD_LIKE = os.environ.get("DDR_MICROPYTHON") or None
# BRIEF section 2, reference/esp8266.md section 12: the 64-bit unix port needs about 1.55x the board's heap (that
# build measured 1.64-1.76x for the ROMFS runs: the rule errs high)
UNIX_PER_BOARD = 1.0 if BOARD_LIKE else 1.55
FREE_AFTER_BOOT = 30 * 1024  # bytes of GC heap free after boot on the ESP8266 (the low end of the 30-35 KB)
BUDGET = 18 * 1024  # the firmware's share of it, at board scale (BRIEF section 8)
MEASURE_HEAPSIZE = 512 * 1024  # large enough that a measuring run never collects for lack of room


class Image:
    """What `build` made: the image, the files for the board's filesystem, and each file in the image."""

    def __init__(self, path, fs_files, entries):
        self.path = path
        self.size = path.stat().st_size
        self.fs_files = fs_files  # [(host path, destination on the board's filesystem)]
        self.entries = entries  # [(path in /rom, bytes)]


def tool(name):
    here = Path(sys.executable).parent / name
    path = str(here) if here.exists() else shutil.which(name)
    if path is None:
        raise DdrError("%s is not installed: run `make` (it installs the pinned toolchain into .venv)" % name)
    return path


_CHECKED = []  # type: list  # BOARD_LIKE once probed


def interpreter():
    """The MicroPython the heap figures come from (BOARD_LIKE above), checked once to be the 32-bit build configured
    like the board (its figures are taken unscaled: any other interpreter's would be wrong by 1.55x)."""
    if BOARD_LIKE is None:
        return tool("micropython")
    if not _CHECKED:
        what = "DDR_MICROPYTHON=%s is not the 32-bit build configured like the board (tests/esp8266like/build.sh)" \
            % BOARD_LIKE
        if not (os.path.isfile(BOARD_LIKE) and os.access(BOARD_LIKE, os.X_OK)):
            raise DdrError(what + ": not an executable file")
        try:
            p = subprocess.run([BOARD_LIKE, "-c", "import sys; print(sys.maxsize, sys.implementation._build)"],
                               capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise DdrError("%s: %s" % (what, exc)) from None
        if p.stdout.split() != [str(2 ** 31 - 1), "esp8266like"]:
            said = (p.stdout.strip() or p.stderr.strip() or "nothing").splitlines()[-1]
            raise DdrError(what + ": it says %r" % said[:80])
        _CHECKED.append(BOARD_LIKE)
    return BOARD_LIKE


def _run(cmd, what, env=None):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    if p.returncode != 0:
        last = ((p.stdout + p.stderr).strip().splitlines() or ["exit %d" % p.returncode])[-1]
        raise DdrError("%s failed: %s" % (what, last))
    return p.stdout


def manifest(board="slave"):
    """The (source under firmware/, destination on the board) pairs of firmware/BOARD/manifest.py, checked."""
    path = FIRMWARE / board / "manifest.py"
    if not path.exists():
        raise DdrError("no manifest for board %r: expected %s" % (board, path))
    files = runpy.run_path(str(path)).get("FILES")
    if not files:
        raise DdrError("%s: no FILES tuple of (source, destination) pairs" % path)
    seen = set()
    for src, dst in files:
        if not (FIRMWARE / src).is_file():
            raise DdrError("%s lists %s, which is not a file under firmware/" % (path, src))
        if dst.startswith("/") or ".." in dst.split("/") or dst in seen:
            raise DdrError("%s: destination %r is absolute, leaves the board's root or repeats" % (path, dst))
        seen.add(dst)
    return tuple(files)


ROM = "/rom/"  # where the board mounts the image (and so each module's __file__: "/rom/master/oled.mpy")


def stage(board, into, march=BOARD_ARCH, mount=None):
    """Compile the manifest's .py files to .mpy under `into` (other files as they are); returns the pairs that
    belong on the filesystem instead. Each .mpy names its destination as its source (under `mount`, where the
    image is mounted, as the file the board will import: then the source name and the module's __file__ are one
    qstr, not two), so the image does not depend on where the tree is checked out."""
    mpy_cross = tool("mpy-cross")
    fs_files = []
    for src, dst in manifest(board):
        if dst in FS_FILES:
            fs_files.append((FIRMWARE / src, dst))
            continue
        out = Path(into) / dst
        out.parent.mkdir(parents=True, exist_ok=True)
        if dst.endswith(".py"):
            out = out.with_suffix(".mpy")
            name = dst if mount is None else mount + dst[:-3] + ".mpy"
            _run([mpy_cross, "-march=" + march, "-s", name, "-o", str(out), str(FIRMWARE / src)], "mpy-cross on " + src)
        else:
            shutil.copyfile(FIRMWARE / src, out)
    return fs_files


def build(board="slave", out_dir=BUILD, march=BOARD_ARCH):
    """Stage the manifest in a temporary directory and build out_dir/BOARD.romfs from it with mpremote; copy the
    filesystem files to out_dir/BOARD-fs/. Raises DdrError if a tool fails or the image does not fit."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    image = out_dir / (board + ".romfs")
    fs_dir = out_dir / (board + "-fs")
    with tempfile.TemporaryDirectory(prefix="ddr-romfs-") as tmp:
        fs_files = stage(board, tmp, march, ROM)
        entries = sorted((p.relative_to(tmp).as_posix(), p.stat().st_size) for p in Path(tmp).rglob("*") if p.is_file())
        # --no-mpy: the stage holds .mpy files only, and mpremote must compile nothing itself (it omits -march)
        _run([tool("mpremote"), "romfs", "--no-mpy", "-o", str(image), "build", tmp], "mpremote romfs build")
    if image.read_bytes()[:3] != HEADER:
        raise DdrError("%s is not a ROMFS image: check the mpremote version (pinned in pyproject.toml)" % image)
    shutil.rmtree(fs_dir, ignore_errors=True)
    fs_dir.mkdir()
    placed = []
    for src, dst in fs_files:
        (fs_dir / dst).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, fs_dir / dst)
        placed.append((fs_dir / dst, dst))
    result = Image(image, placed, entries)
    if result.size > PARTITION_BYTES:
        raise DdrError("%s is %d bytes, more than the %d-byte ROMFS partition of FLASH_2M_ROMFS: ship fewer files"
                       % (image, result.size, PARTITION_BYTES))
    return result


# What a frozen build takes from the port besides the firmware: the slave's is for 1 MB boards (FLASH_1M, which uses the
# port's own manifest), the master's for the ESP8266_GENERIC build of 2 MB boards, whose manifest freezes the ssd1306
# driver the OLED page uses (boards/ESP8266_GENERIC/manifest_2MiB.py, which includes the port's); the unix build
# configured like the board (tests/esp8266like/) freezes asyncio, as the 2 MB manifest does.
FROZEN_BASE = {"slave": "$(PORT_DIR)/boards/manifest.py", "master": "$(BOARD_DIR)/manifest_2MiB.py"}
UNIX_FROZEN_BASE = "$(MPY_DIR)/extmod/asyncio"


def source_digest(board):
    """SHA-256 of the firmware a frozen build of `board` holds (every manifest file but main.py, path and bytes): what
    its BOARD._build module says, so that a build from other sources is told apart (_frozen_check, ddr deploy)."""
    h = hashlib.sha256()
    for src, dst in manifest(board):
        if dst not in FS_FILES:
            # (line endings as LF: a checkout that converts them holds the same firmware)
            h.update(dst.encode() + b"\0" + (FIRMWARE / src).read_bytes().replace(b"\r\n", b"\n") + b"\0")
    return h.hexdigest()


def fs_main(board):
    """The host file the board runs as main.py from its filesystem (its manifest's main.py entry)."""
    mains = [src for src, dst in manifest(board) if dst == "main.py"]
    if not mains:
        raise DdrError("the %s manifest ships no main.py" % board)
    return FIRMWARE / mains[0]


def frozen_manifest(board="slave", where=BUILD, base=None):
    """A MicroPython manifest (FROZEN_MANIFEST) that freezes what the ROMFS image holds into a firmware build: for
    boards without a ROMFS partition (the slave on 1 MB of flash), or where the heap needs it (the master with
    Wi-Fi and the OLED: docs/memory.md, "Frozen"); main.py stays on the filesystem as with ROMFS. `base`: the
    manifest included first (FROZEN_BASE[board] by default). Paths are relative to `where`, the manifest's folder
    (manifestfile.py resolves them from there). Also freezes `where`/frozen-BOARD/BOARD/_build.py, which it writes:
    DIGEST, the sources' source_digest (nothing imports it running: it costs the board no heap)."""
    rel = os.path.relpath(FIRMWARE, where)
    stamp = Path(where) / ("frozen-" + board)
    (stamp / board).mkdir(parents=True, exist_ok=True)
    (stamp / board / "_build.py").write_text("# Written by ddr.romfs.frozen_manifest: the frozen firmware's sources.\n"
                                             "DIGEST = %r\n" % source_digest(board))
    lines = ["# From firmware/%s/manifest.py by `make romfs%s`: the port's modules plus the %s's (docs/memory.md)"
             % (board, "" if board == "slave" else "-" + board, board), 'include("%s")' % (base or FROZEN_BASE[board])]
    for src, dst in manifest(board):
        if dst in FS_FILES:
            continue
        if src != dst or not dst.endswith(".py"):
            raise DdrError("cannot freeze %s as %s: frozen modules keep their source path and must be .py" % (src, dst))
        lines.append('module("%s", base_path="%s")' % (dst, rel))
    lines.append('module("%s/_build.py", base_path="%s")' % (board, stamp.name))
    return "\n".join(lines) + "\n"


UNIX_BLOCK_BYTES = 16 if BOARD_LIKE else 32  # a GC block (4 words); a boxed float takes one on the 64-bit port

# The board's qstr pools, computed rather than scaled (docs/memory.md, "The qstr pools"): py/qstr.c's qstr_add()
# makes a pool twice the size of the last one when that is full, and the last static pool (the frozen modules',
# mp_qstr_frozen_const_pool) says 10 entries whatever it holds (tools/mpy-tool.py: qstr_pool_alloc = min(len, 10)),
# so a program's first name takes a pool of 20, then 40, 80, 160, 320, 640 ... Nothing before main.py interns a
# name on the ESP8266 build. An entry is a pointer, a 2-byte hash (MICROPY_QSTR_BYTES_IN_HASH at the port's
# EXTRA_FEATURES level) and a 1-byte length; a pool adds a 24-byte header (py/qstr.h qstr_pool_t); GC blocks are 16
# bytes. A name read from a ROMFS .mpy keeps its characters in flash.
BOARD_QSTR_FIRST_POOL = 20
BOARD_QSTR_ENTRY_BYTES = 4 + 2 + 1
BOARD_QSTR_POOL_HEADER = 24
BOARD_BLOCK_BYTES = 16


def board_qstr_pools(names):
    """Bytes of the board's qstr pools once `names` names are interned (0 for none)."""
    total, alloc, room = 0, BOARD_QSTR_FIRST_POOL, 0
    while room < names:
        total += -(-(BOARD_QSTR_POOL_HEADER + BOARD_QSTR_ENTRY_BYTES * alloc) // BOARD_BLOCK_BYTES) * BOARD_BLOCK_BYTES
        room += alloc
        alloc *= 2
    return total


def _qstrs(out, label):
    """(names, pool bytes without their characters) from micropython.qstr_info()'s line after `label`, or None."""
    lines = out.splitlines()
    if label not in lines:
        return None
    i = lines.index(label) + 1
    f = dict(kv.split("=") for kv in lines[i].split(":", 1)[1].replace(",", " ").split())
    return int(f["n_qstr"]), int(f["n_total_bytes"]) - int(f["n_str_data_bytes"])


# (image digest, modules) -> firmware_names': the same image counted once (smallest_heap runs heap_use ten times)
_NAMES = {}  # type: dict


def firmware_names(board, image, modules):
    """How many names the firmware interns when `modules` (those a heap run loaded from its image: board.py too in
    a whole board's run) are imported into an interpreter that has interned almost nothing of its own
    (tests/upy/romfs_modules.py), plus main.py's file name: as on the board, where the first name interned is the
    firmware's. Names romfs_modules.py itself interned first (a dozen: gc, sys, name, ...) are not counted. An
    overestimate by the names the ESP8266 firmware has built in and the unix port has not (its network module,
    SoftI2C, the frozen ssd1306: about 40, docs/memory.md)."""
    if not modules:
        return 0
    key = (hashlib.sha256(Path(image).read_bytes()).hexdigest(), tuple(sorted(modules)))
    if key not in _NAMES:
        out = _run([interpreter(), "-X", "heapsize=%d" % MEASURE_HEAPSIZE, str(UPY / "romfs_modules.py"),
                    str(image)] + list(modules), "the firmware's names from its image",
                   dict(os.environ, MICROPYPATH=str(UPY)))
        counts = [int(ln.split("n_qstr=")[1].split(",")[0]) for ln in out.splitlines() if ln.startswith("qstr pool:")]
        # + "main.py", the file the board compiles first (its other names are board.py's or built in)
        _NAMES[key] = counts[-1] - counts[0] + 1
    return _NAMES[key]


def _live_floats(out, script="heap_slave", when=""):
    """Floats alive at the end of a heap run: the F blocks of the heap map heap_slave.py (heap_master.py) prints
    after its last collection (or at an earlier point `when`: heap_master.py's " modules", " node", " path" ...).
    They cost the board nothing (floats live inside the object there), so they leave the figure."""
    lines = out.splitlines()
    try:
        a = lines.index(script + " layout" + when + ":")
        b = lines.index(script + " layout end", a)
    except ValueError:
        return 0
    return sum(ln.split(":", 1)[1].count("F") for ln in lines[a + 1:b] if ":" in ln and "GC" not in ln
               and not ln.startswith(("mem", "stack", " No.")))


def _frozen_check(board, path):
    """For deploy="frozen": the interpreter (DDR_MICROPYTHON, built by tests/esp8266like/build.sh SRC OUT BOARD) has
    the board's modules frozen in, and nothing on `path` (which leaves out the firmware's folder) could supply them
    instead: a heap run from it measures the frozen firmware."""
    if BOARD_LIKE is None:
        raise DdrError("a frozen heap run needs DDR_MICROPYTHON: a build with the %s frozen in (tests/esp8266like/"
                       "build.sh MICROPYTHON_SRC OUT_DIR %s)" % (board, board))
    probe = "from %s import _build\nimport %s.node\nprint('frozen: ' + _build.DIGEST)\n" % (board, board)
    with tempfile.TemporaryDirectory(prefix="ddr-frozen-") as tmp:
        script = Path(tmp) / "probe.py"
        script.write_text(probe)
        p = subprocess.run([interpreter(), str(script)], capture_output=True, text=True, timeout=60,
                           env=dict(os.environ, MICROPYPATH=":".join([".frozen"] + path)))
        q = subprocess.run([interpreter(), str(script)], capture_output=True, text=True, timeout=60,
                           env=dict(os.environ, MICROPYPATH=":".join(path)))
    if "frozen: " not in p.stdout or q.returncode == 0:
        raise DdrError("%s has not the %s's modules frozen in (or they are on the path too): build it with "
                       "tests/esp8266like/build.sh MICROPYTHON_SRC OUT_DIR %s" % (BOARD_LIKE, board, board))
    if "frozen: " + source_digest(board) not in p.stdout:
        raise DdrError("%s has the %s frozen in from other sources than firmware/ now holds: build it again "
                       "(tests/esp8266like/build.sh MICROPYTHON_SRC OUT_DIR %s)" % (BOARD_LIKE, board, board))


def heap_use(deploy="romfs", board="slave", what="node", heapsize=MEASURE_HEAPSIZE, image=None):
    """Run tests/upy/heap_BOARD.py on the unix port: the whole slave (what="node") or its velocity loop ("loop"),
    or the whole master with a path goal (board="master", what="node"), the firmware from a ROMFS image
    (deploy="romfs", `image` or one built here), from .mpy files ("mpy"), from the sources ("py"), or frozen into the
    interpreter ("frozen": DDR_MICROPYTHON built with the board's modules in, _frozen_check). Returns its
    figures (bytes of the unix port's heap, the image's own bytes left out) plus `board_bytes`: the larger of the
    built and peak figures, less the boxed floats, over UNIX_PER_BOARD. The .mpy files are compiled for the unix
    port's arch: the same bytes as the board's while the firmware has no @native/@viper code."""
    script = "heap_" + board
    if not (UPY / (script + ".py")).is_file():
        raise DdrError("no heap run for board %r: expected %s" % (board, UPY / (script + ".py")))
    with tempfile.TemporaryDirectory(prefix="ddr-heap-") as tmp:
        args = []
        path = [str(UPY), str(ROOT)]  # (ROOT: the simulator's board fakes, sim/; firmware stays under firmware/)
        if deploy == "romfs":
            args = [str(image or build(board, tmp, UNIX_ARCH).path)]
        elif deploy == "mpy":
            stage(board, tmp, UNIX_ARCH)
            path.insert(0, tmp)
        elif deploy == "py":
            path.insert(0, str(FIRMWARE))
        elif deploy == "frozen":
            _frozen_check(board, path)
            path.insert(0, ".frozen")
        else:
            raise DdrError("deploy must be romfs, mpy, py or frozen, not %r" % deploy)
        env = dict(os.environ, MICROPYPATH=":".join(path))
        out = _run([interpreter(), "-X", "heapsize=%d" % heapsize, str(UPY / (script + ".py")), what] + args,
                   "the %s %s heap run from %s at heapsize %d" % (board, what, deploy, heapsize), env)
        # (a module may be listed twice, or only at the boot: the master drops its settings' modules after it)
        loaded = sorted({ln.split()[2] for ln in out.splitlines() if ln.startswith(script + " module ")})
        names = firmware_names(board, args[0], loaded) if deploy == "romfs" else 0
    line = [s for s in out.splitlines() if s.startswith("%s %s: ok;" % (script, what))]
    if not line:
        raise DdrError("the %s %s heap run from %s printed no figures: %s" % (board, what, deploy, out.strip()[-200:]))
    figures = {k: int(v) for k, v in (kv.split("=") for kv in line[0].split(";", 1)[1].split())}
    figures["float_bytes"] = _live_floats(out, script) * UNIX_BLOCK_BYTES
    for when in ("modules", "boot", "node", "path", "replan", "built"):  # heap_master.py's earlier maps
        if "%s layout %s:" % (script, when) in out:
            figures["float_bytes_" + when] = _live_floats(out, script, " " + when) * UNIX_BLOCK_BYTES
    # the largest stage, each less the floats alive at it (those after the run where a stage has no map of its own)
    used = max(figures["used_built"] - figures.get("float_bytes_built", figures["float_bytes"]),
               figures["used_peak"] - figures["float_bytes"])
    for when in ("boot", "replan"):  # the master's boot, its settings' modules still loaded (board.unload_settings),
        if figures.get("used_" + when):  # and a new goal planned while one runs (Wi-Fi: the host's)
            used = max(used, figures["used_" + when] - figures["float_bytes_" + when])
    figures["board_bytes"] = int(round(used / UNIX_PER_BOARD))
    # the cross-check with the qstr pools computed for the board instead of scaled from the run's (whose first pools
    # hold the harness's own names, and whose doublings fall elsewhere)
    # (from ROMFS the loader interns every name of a module's qstr table at import; frozen, the names are in flash
    # and only those the firmware makes as it runs are interned: its modules' dotted names, a few more)
    base, end = _qstrs(out, script + " qstr base:"), _qstrs(out, script + " qstr end:")
    if deploy == "frozen" and base and end:
        names = end[0] - base[0]
    if base and end and names:
        figures["names"] = names
        figures["unix_pool_bytes"] = end[1] - base[1]
        figures["board_pool_bytes"] = board_qstr_pools(names)
        figures["board_bytes_pools"] = int(round((used - figures["unix_pool_bytes"]) / UNIX_PER_BOARD)) + \
            figures["board_pool_bytes"]
    return figures


def board_heapsize(figures, free=FREE_AFTER_BOOT):
    """The `-X heapsize` at which a run like the one that measured `figures` starts its firmware with `free` bytes
    (board scale) free, i.e. free * UNIX_PER_BOARD on the unix port: the board's heap after boot, at scale."""
    overhead = figures["heap_total"] - figures["free0"]  # the port's own start-up, the stand-ins and any image
    return int((overhead + free * UNIX_PER_BOARD) * MEASURE_HEAPSIZE / figures["heap_total"]) + 1


def smallest_heap(deploy="romfs", board="slave", what="node", step=256):
    """The smallest `-X heapsize` (to `step` bytes) at which heap_use runs, and that run's figures: its `free0` is
    the free heap the firmware needs when it starts to load, transient peaks (compiling .py, loading .mpy) and
    fragmentation included, which the collected figures miss. About ten runs."""
    with tempfile.TemporaryDirectory(prefix="ddr-heap-") as tmp:
        image = build(board, tmp, UNIX_ARCH).path if deploy == "romfs" else None
        best = heap_use(deploy, board, what, image=image)
        lo = best["heap_total"] - best["free0"] + best["used_built"]
        hi = MEASURE_HEAPSIZE
        while hi - lo > step:
            mid = (lo + hi) // 2
            try:
                best = heap_use(deploy, board, what, mid, image)
                hi = mid
            except DdrError:
                lo = mid
    return hi, best


def module_heap(deploy="romfs", board="slave"):
    """[(module, unix heap bytes its import kept, of which qstr pool growth)], imported one after another in
    manifest order (tests/upy/romfs_modules.py); a row includes what the module imports first, and the pool grows
    by doubling, so rows are lumpy."""
    names = [d[:-3].replace("/", ".") for s, d in manifest(board)
             if d.endswith(".py") and d not in FS_FILES and not d.endswith(("__init__.py", "board.py"))]
    with tempfile.TemporaryDirectory(prefix="ddr-heap-") as tmp:
        path = [str(UPY)]
        if deploy == "romfs":
            args = [str(build(board, tmp, UNIX_ARCH).path)]
        else:
            stage(board, tmp, UNIX_ARCH)
            path.insert(0, tmp)
            args = ["-"]
        env = dict(os.environ, MICROPYPATH=":".join(path))
        out = _run([interpreter(), "-X", "heapsize=%d" % MEASURE_HEAPSIZE, str(UPY / "romfs_modules.py")]
                   + args + names, "the module heap run from " + deploy, env)
    rows, pool = [], None
    for s in out.splitlines():
        if s.startswith("qstr pool:"):
            f = dict(kv.split("=") for kv in s.split(":", 1)[1].replace(",", " ").split())
            now = int(f["n_total_bytes"]) - int(f["n_str_data_bytes"]) * (deploy == "romfs")  # ROMFS: chars in flash
            if rows and pool is not None:
                rows[-1][2] = now - pool
            pool = now
        elif s.startswith("module "):
            name, heap = s.split()[1:3]
            rows.append([name, int(heap.split("=")[1]), 0])
    return [tuple(r) for r in rows]


def report(board="slave"):
    """The tables of docs/memory.md, measured now (`python -m ddr.romfs --measure`; about a minute)."""
    out = []
    with tempfile.TemporaryDirectory(prefix="ddr-romfs-") as tmp:
        image = build(board, tmp)
        out.append("image %d bytes, %.1f %% of %d; .mpy files total %d" % (image.size, 100.0 * image.size
                   / PARTITION_BYTES, PARTITION_BYTES, sum(n for _, n in image.entries)))
        out += ["  /rom/%s %d" % e for e in image.entries]
    out.append("deploy what used_built used_peak board_scale smallest_heapsize free_needed free_needed_board")
    for deploy in ("romfs", "mpy", "py"):
        for what in ("node", "loop"):
            f = heap_use(deploy, board, what)
            smallest, g = smallest_heap(deploy, board, what)
            out.append("%s %s %d %d %d %d %d %d" % (deploy, what, f["used_built"], f["used_peak"], f["board_bytes"],
                                                    smallest, g["free0"], round(g["free0"] / UNIX_PER_BOARD)))
    for deploy in ("romfs", "mpy"):
        out.append("module heap from %s (unix bytes kept by each import, of which qstr pool growth)" % deploy)
        out += ["  %s %d %d" % r for r in module_heap(deploy, board)]
    return "\n".join(out)


def bench_figures(board="slave"):
    """`ddr bench --json`'s romfs_image_bytes (the image `make romfs` builds) and heap_free_bytes_board_scale:
    FREE_AFTER_BOOT minus the whole slave's heap use started from the image, at board scale (heap_use)."""
    with tempfile.TemporaryDirectory(prefix="ddr-romfs-") as tmp:
        size = build(board, tmp).size
    used = heap_use("romfs", board)["board_bytes"]
    return {"romfs_image_bytes": size, "heap_free_bytes_board_scale": FREE_AFTER_BOOT - used}


def main(argv=None):
    """`python -m ddr.romfs [BOARD]`: what `make romfs` runs; `--measure` prints the tables of docs/memory.md."""
    argv = sys.argv[1:] if argv is None else argv
    measure = "--measure" in argv
    argv = [a for a in argv if a != "--measure"]
    board = argv[0] if argv else "slave"
    try:
        if measure:
            print(report(board))
            return 0
        image = build(board)
        frozen = BUILD / (board + "-frozen-manifest.py")
        frozen.write_text(frozen_manifest(board))
    except DdrError as e:
        print("error: %s" % e, file=sys.stderr)
        return 1
    print("%s: %d bytes, %.1f %% of the %d-byte ROMFS partition, %d files"
          % (image.path.relative_to(ROOT), image.size, 100.0 * image.size / PARTITION_BYTES, PARTITION_BYTES,
             len(image.entries)))
    for path, dst in image.fs_files:
        print("%s: for the board's filesystem, as :%s" % (path.relative_to(ROOT), dst))
    print("%s: FROZEN_MANIFEST for a %s" % (frozen.relative_to(ROOT), "1 MB board's firmware build" if board == "slave"
                                             else "firmware build with the master frozen in (make firmware-master)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
