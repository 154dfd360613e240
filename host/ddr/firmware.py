# `ddr firmware BOARD --micropython DIR`: a MicroPython build for the ESP8266 with a board's firmware frozen in, made
# in a MicroPython v1.28.0 checkout with the port's toolchain in Docker (ports/esp8266/README.md), with a dry run
# that prints every command line and runs none.
#
# Why: from a ROMFS image the master with Wi-Fi and the OLED needs about 29 KB of the board's 30-35 KB of free heap;
# frozen, its raw code, names and constants stay in flash and it needs about 17 KB, inside the 18 KB budget
# (docs/memory.md, "Frozen"). The master's build is ESP8266_GENERIC for boards with 2 MB of flash or more, whose
# own manifest (frozen ssd1306 driver included) the generated one includes; the slave's is FLASH_1M, for 1 MB boards.
# Then `ddr flash --firmware` the image it names, and `ddr deploy BOARD --frozen` for main.py.
import os
import re
import shutil
import subprocess
from pathlib import Path

from ddr import romfs
from ddr.deploy import _quote, check_firmware
from ddr.errors import DdrError

IMAGE = "larsks/esp-open-sdk"  # the toolchain and SDK image ports/esp8266/README.md recommends
VARIANT = {"master": None, "slave": "FLASH_1M"}  # (None: the board's default variant, 2 MiB of flash or more)
VERSION = "1.28"  # the release the boards run (BRIEF section 15)


def output(board, src):
    """The firmware image the build writes."""
    v = VARIANT[board]
    return Path(src) / "ports" / "esp8266" / ("build-ESP8266_GENERIC" + ("-" + v if v else "")) / "firmware.bin"


def check_source(src):
    """`src` must be a MicroPython checkout of VERSION with the ESP8266 port; raises DdrError."""
    p = Path(src)
    conf = p / "py" / "mpconfig.h"
    if not conf.is_file() or not (p / "ports" / "esp8266" / "Makefile").is_file():
        raise DdrError("%s is not a MicroPython source tree with ports/esp8266 (git clone -b v%s.0 "
                       "https://github.com/micropython/micropython)" % (src, VERSION))
    text = conf.read_text(errors="replace")
    major = re.search(r"#define MICROPY_VERSION_MAJOR \(?(\d+)", text)
    minor = re.search(r"#define MICROPY_VERSION_MINOR \(?(\d+)", text)
    got = "%s.%s" % (major.group(1), minor.group(1)) if major and minor else "unknown"
    if got != VERSION:
        raise DdrError("%s is MicroPython %s; the boards run v%s.0 (git -C %s checkout v%s.0)" % (
            src, got, VERSION, src, VERSION))


def _docker(home, uid, workdir, *cmd):
    return ["docker", "run", "--rm", "-v", "%s:%s" % (home, home), "-u", str(uid), "-w", str(workdir), IMAGE] + \
        list(cmd)


def build_commands(board, src, manifest, home, uid):
    """The command lines, in order: the port's submodules (micropython-lib for its frozen drivers), mpy-cross and
    the firmware in the toolchain's container, which sees `home` at the same path (so the checkout and this
    repository must both be under it)."""
    port = Path(src) / "ports" / "esp8266"
    make = ["make", "-j", "BOARD=ESP8266_GENERIC"] + (["BOARD_VARIANT=" + VARIANT[board]] if VARIANT[board] else []) + \
        ["FROZEN_MANIFEST=" + str(manifest)]
    return [
        ["make", "-C", str(port), "submodules"],
        _docker(home, uid, src, "make", "-C", "mpy-cross"),
        _docker(home, uid, port, *make),
    ]


def _under(path, home):
    try:
        Path(path).resolve().relative_to(Path(home).resolve())
        return True
    except ValueError:
        return False


def build(board, src, dry_run=False, say=print, home=None, uid=None):
    """Write the board's frozen manifest and build (or, dry, print) the firmware; returns the command lines."""
    if board not in VARIANT:
        raise DdrError("no such board %r: master or slave" % board)
    src = Path(src).expanduser().resolve()
    check_source(src)
    home = Path(home or Path.home()).resolve()
    uid = os.getuid() if uid is None else uid
    for what, path in (("the MicroPython checkout", src), ("this repository", romfs.ROOT)):
        if any(c.isspace() for c in str(path)):
            raise DdrError("%s (%s) has a space in its path, which make cannot take in FROZEN_MANIFEST: move it" % (
                what, path))
        if not _under(path, home):
            raise DdrError("%s (%s) must be under %s: the toolchain's container sees only that folder" % (
                what, path, home))
    romfs.BUILD.mkdir(parents=True, exist_ok=True)
    manifest = romfs.BUILD / (board + "-frozen-manifest.py")
    manifest.write_text(romfs.frozen_manifest(board))
    cmds = build_commands(board, src, manifest.resolve(), home, uid)
    if dry_run:
        say("# %s: FROZEN_MANIFEST for the %s (written); the build writes %s" % (manifest, board, output(board, src)))
        for c in cmds:
            say(" ".join(_quote(a) for a in c))
        return cmds
    for name in ("make", "docker"):
        if shutil.which(name) is None:
            raise DdrError("%s is not installed: the build runs the port's toolchain in Docker "
                           "(ports/esp8266/README.md)" % name)
    for c, what in zip(cmds, ("fetching the port's submodules", "building mpy-cross in the toolchain's container",
                              "building the firmware in the toolchain's container")):
        say(what)
        p = subprocess.run(c)
        if p.returncode != 0:
            raise DdrError("%s failed (exit %d): see its output above" % (what, p.returncode))
    image = output(board, src)
    size, frozen = check_firmware(image)
    if frozen != board:
        raise DdrError("%s does not hold the %s's frozen firmware" % (image, board))
    say("done: %s (%d bytes); next: ddr flash --port PORT --firmware %s, then ddr deploy %s --port PORT --frozen"
        % (image, size, image, board))
    return cmds
