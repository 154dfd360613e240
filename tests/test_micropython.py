# The firmware on the real MicroPython toolchain: the unix-port test run, allocation-free handlers, the xtensa
# build, the ESP8266 heap budget and the type check against the ESP8266 stubs. A missing tool fails, never skips.
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ddr import romfs

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
# The whole slave from .mpy files on the filesystem (not how it ships: ROMFS, tests/test_romfs.py) needs about 60 KB
# free here (-X heapsize=70,200), 38 KB at board scale, more than the board has: this bound only catches growth
# (docs/memory.md).
HEAPSIZE_WHOLE = 80000
STUBS = ROOT / ".venv" / "stubs"


def tool(name):
    here = Path(sys.executable).parent / name
    path = str(here) if here.exists() else shutil.which(name)
    if path is None:
        pytest.fail("%s is not installed: run `make` (it installs the pinned toolchain into .venv)" % name)
    return path


def run(cmd, env=None, cwd=ROOT):
    full = dict(os.environ)
    full.update(env or {})
    p = subprocess.run(cmd, cwd=cwd, env=full, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout + p.stderr


def test_firmware_tests_pass_under_the_unix_port():
    code, out = run([tool("micropython"), "tests/upy_runner.py"])
    assert code == 0, out
    assert " 0 failed" in out and "MicroPython" in out


def test_encoder_handlers_do_not_allocate():
    code, out = run([tool("micropython"), "tests/upy/handler_alloc.py"], {"MICROPYPATH": "firmware:."})
    assert code == 0, out
    assert "handler_alloc: ok" in out


def test_the_link_path_does_not_allocate():
    code, out = run([tool("micropython"), "tests/upy/link_alloc.py"], {"MICROPYPATH": "firmware:."})
    assert code == 0, out
    assert "link_alloc: ok" in out


def _compile(src, dst, arch=True):
    dst.parent.mkdir(parents=True, exist_ok=True)
    cmd = [tool("mpy-cross")] + (["-march=xtensa"] if arch else []) + ["-o", str(dst), str(src)]
    return run(cmd)


def test_every_firmware_file_compiles_for_the_esp8266(tmp_path):
    files = sorted(FIRMWARE.rglob("*.py"))
    assert len(files) >= 10
    for f in files:
        code, out = _compile(f, tmp_path / f.relative_to(FIRMWARE).with_suffix(".mpy"))
        assert code == 0, "%s: %s" % (f, out)


def _heap_run(what, heapsize=None):
    # the manifest's files compiled by mpy-cross into .mpy, with minimal stand-ins for machine (built in on the board)
    for name in ("mpy-cross", "micropython"):
        tool(name)
    if heapsize is None:  # 30 KB free after boot, at the unix port's scale (x1.55)
        heapsize = romfs.board_heapsize(romfs.heap_use("mpy", what=what))
    fig = romfs.heap_use("mpy", what=what, heapsize=heapsize)
    print("%s from .mpy files at -X heapsize=%d: %s" % (what, heapsize, fig))
    return fig


def test_velocity_loop_runs_inside_the_esp8266_heap_budget():
    # even from .mpy files on the filesystem, the velocity loop alone fits the ~30 KB the board has after boot
    _heap_run("loop")


def test_whole_slave_runs_inside_its_measured_heap():
    _heap_run("node", HEAPSIZE_WHOLE)


def test_firmware_type_checks_against_the_esp8266_stubs():
    if not (STUBS / "machine.pyi").exists():
        pytest.fail("ESP8266 stubs missing in %s: run `make`" % STUBS)
    code, out = run([sys.executable, "-m", "mypy", "--config-file", "mypy.ini", "slave", "common"], cwd=FIRMWARE)
    assert code == 0, out
