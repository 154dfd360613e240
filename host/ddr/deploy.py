# `ddr flash` and `ddr deploy`: MicroPython onto a board (esptool), then the firmware's ROMFS image and main.py onto
# it (mpremote), with a dry run that prints every command line and runs none.
#
# The firmware is MicroPython's ESP8266_GENERIC in its FLASH_2M_ROMFS variant (a 320 KB ROMFS partition on a board
# with at least 2 MB of flash: docs/memory.md), or a build with a board's modules frozen in (`ddr firmware`: the
# master with Wi-Fi and the OLED needs it to stay inside its heap budget). An image is taken for the first when it
# starts with the ESP8266's image magic (0xE9) and carries the VfsRom class (the qstr "VfsRom": only ROMFS builds
# have it), for the second when it carries a board's frozen node module (its source name, "master/node.py"). A
# frozen board gets main.py (and its settings) alone: `ddr deploy BOARD --frozen`. Deploying needs the board at
# its REPL: the GPIO16 jumper fitted at reset (docs/pins.md), since the firmware otherwise takes UART0.
import hashlib
import re
import subprocess
from pathlib import Path

from ddr.errors import DdrError
from ddr.romfs import tool

FIRMWARE_URL = "https://micropython.org/download/ESP8266_GENERIC/"
IMAGE_NAME = "ESP8266_GENERIC-FLASH_2M_ROMFS-*.bin"
MIN_FLASH_MB = 2
FROZEN_MARK = {board: (board + "/node.py").encode() for board in ("master", "slave")}
FROZEN_MIN_FLASH_MB = {"master": 2, "slave": 1}  # ESP8266_GENERIC's 2 MiB build; the slave's FLASH_1M one
BAUD = 460800
_SIZE = re.compile(r"Detected flash size:\s*(\S+)")
_ROMFS = re.compile(r"ROMFS0 partition has size (\d+) bytes")
# On the board: boot.py off (the first boot writes one, and it would run with Ctrl-C still on) and any copy of the
# firmware's packages on the filesystem, which would shadow /rom (sys.path has '' before '/rom').
_CLEAN = ("import os\n"
          "def rm(p):\n"
          " try:\n"
          "  for e in os.listdir(p): rm(p + '/' + e)\n"
          "  os.rmdir(p)\n"
          " except OSError:\n"
          "  os.remove(p)\n"
          "for p in ('boot.py', 'slave', 'master', 'common'):\n"
          " if p in os.listdir(): rm(p)\n")
# On the board: the SHA-256 of the first N bytes of ROMFS partition 0, read a block or 1 KB at a time
_ROM_HASH = ("import vfs, hashlib, binascii\n"
             "d = vfs.rom_ioctl(2, 0)\n"
             "h = hashlib.sha256()\n"
             "n = %d\n"
             "if hasattr(d, 'readblocks'):\n"
             " b = bytearray(d.ioctl(5, 0)); i = 0\n"
             " while n > 0:\n"
             "  d.readblocks(i, b); h.update(b if n >= len(b) else b[:n]); n -= len(b); i += 1\n"
             "else:\n"
             " for o in range(0, n, 1024): h.update(d[o:o + 1024 if o + 1024 < n else n])\n"
             "print(binascii.hexlify(h.digest()).decode())\n")
_SAY = {"boot.py": "removing boot.py and old firmware folders", "image": "deploying the ROMFS image",
        "main.py": "copying main.py", "settings": "copying master.json", "reset": "resetting the board"}


def frozen_board(data):
    """The board whose firmware an image has frozen in (a build of `ddr firmware`), or None; raises DdrError for an
    image that claims both."""
    found = [board for board, mark in FROZEN_MARK.items() if mark in data]
    if len(found) > 1:
        raise DdrError("the image has both boards' firmware frozen in: build one board's (ddr firmware master|slave)")
    return found[0] if found else None


def check_firmware(path):
    """Raise DdrError unless `path` looks like an ESP8266 FLASH_2M_ROMFS MicroPython image, or one with a board's
    firmware frozen in. Returns (its size, the frozen board or None)."""
    p = Path(path)
    hint = "download %s from %s" % (IMAGE_NAME, FIRMWARE_URL)
    try:
        st = p.stat()
    except OSError as exc:
        raise DdrError("cannot read the firmware %s: %s" % (path, exc.strerror)) from None
    if not p.is_file():
        raise DdrError("the firmware %s is not a file" % path)
    if not 256 * 1024 <= st.st_size <= 2 * 1024 * 1024:
        raise DdrError("%s is %d bytes, not an ESP8266 firmware image (256 KB to 2 MB): %s" % (path, st.st_size, hint))
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise DdrError("cannot read the firmware %s: %s" % (path, exc.strerror)) from None
    # the ESP8266's v1 image header: magic 0xE9, then the entry point in its instruction RAM (0x4010xxxx); other
    # Espressif chips share the magic but not that address
    if data[:1] != b"\xe9" or data[6:8] != b"\x10\x40":
        raise DdrError("%s is not an ESP8266 firmware image: %s" % (path, hint))
    if b"MicroPython" not in data:
        raise DdrError("%s is not a MicroPython firmware: %s" % (path, hint))
    board = frozen_board(data)
    if b"VfsRom" not in data and board is None:
        raise DdrError("%s has no ROMFS support (not the FLASH_2M_ROMFS variant) and no robot firmware frozen in: %s, "
                       "or build one with `ddr firmware`" % (path, hint))
    return len(data), board


def _esptool(port, *args):
    return [tool("esptool"), "--chip", "esp8266", "--port", port] + list(args)


def flash_commands(port, firmware, baud=BAUD, flash_mode=None):
    """The esptool command lines `ddr flash` runs: the flash size check, the erase, the write (some NodeMCU boards
    need flash_mode "dout", and a poor cable a lower baud)."""
    mode = ["--flash-mode", flash_mode] if flash_mode else []
    return [
        _esptool(port, "flash-id"),
        _esptool(port, "erase-flash"),
        _esptool(port, "--baud", str(baud), "write-flash", "--flash-size", "detect", *mode, "0", str(firmware)),
    ]


def _mpremote(port, *args):
    return [tool("mpremote"), "connect", port] + list(args)


def check_settings(board, path):
    """The master's settings file, checked as the board will check it (master.config.merged); raises DdrError. The
    slave's settings are the slave's own to write (SET_GAINS / SET_CONFIG: its file is checksummed)."""
    import json

    if board != "master":
        raise DdrError("--settings is for the master (master.json); the slave's settings go over its link (SET_GAINS, "
                       "SET_CONFIG), which writes its checksummed slave.json itself")
    try:
        with open(path) as f:
            doc = json.load(f)
    except OSError as exc:
        raise DdrError("cannot read %s: %s" % (path, exc.strerror)) from None
    except ValueError as exc:
        raise DdrError("%s is not JSON: %s" % (path, exc)) from None
    if not isinstance(doc, dict):
        raise DdrError("%s must hold a JSON object of master settings (master/config.py's keys)" % path)
    from master import config

    try:
        config.merged(doc)
    except (ValueError, TypeError) as exc:
        raise DdrError("%s: %s (the board would ignore the whole file and run on its defaults)" % (path, exc)) from None
    return doc


def _main_py(image):
    """The host file the image's board runs as main.py (from its manifest)."""
    mains = [src for src, dst in image.fs_files if dst == "main.py"]
    if not mains:
        raise DdrError("the %s manifest ships no main.py" % image.path.stem)
    return mains[0]


# On a board with its firmware frozen in, before anything is changed: the node module and the build's digest
# (romfs.frozen_manifest's BOARD._build) import from the frozen code alone (sys.path cut to it: a ROMFS image or the
# filesystem's folders would otherwise answer too); never raises (mpremote would only say it failed)
_FROZEN_CHECK = ("import sys\n"
                 "sys.path[:] = ['.frozen']\n"
                 "try:\n"
                 " import %s.node\n"
                 "except ImportError:\n"
                 " print('frozen: none')\n"
                 "else:\n"
                 " try:\n"
                 "  from %s import _build\n"
                 "  print('frozen: ' + _build.DIGEST)\n"
                 " except ImportError:\n"
                 "  print('frozen: unstamped')\n")


def deploy_commands(port, image, settings=None, frozen=None, main=None):
    """The mpremote command lines `ddr deploy` runs for a built romfs.Image, in order, as (step, argv): the
    partition check, boot.py off (the first boot writes one, and it would run with Ctrl-C still on), the image,
    main.py (and the master's settings file), the checks, the reset. frozen: the board's name, when its firmware
    is frozen into the MicroPython build on it (`ddr firmware`): no partition and no image, a check that the
    firmware imports instead (image may be None then, with `main` the main.py to copy)."""
    main = main or _main_py(image)
    if frozen is None:
        steps = [("query", _mpremote(port, "romfs", "query")), ("boot.py", _mpremote(port, "exec", _CLEAN)),
                 ("image", _mpremote(port, "romfs", "deploy", str(image.path)))]
    else:
        steps = [("check frozen", _mpremote(port, "exec", _FROZEN_CHECK % (frozen, frozen))),
                 ("boot.py", _mpremote(port, "exec", _CLEAN))]
    steps.append(("main.py", _mpremote(port, "fs", "cp", str(main), ":main.py")))
    if settings is not None:
        steps.append(("settings", _mpremote(port, "fs", "cp", str(settings), ":master.json")))
        steps.append(("check settings", _mpremote(port, "sha256sum", ":master.json")))
    steps.append(("check main.py", _mpremote(port, "sha256sum", ":main.py")))
    if frozen is None:
        steps += [("check image", _mpremote(port, "exec", _ROM_HASH % image.size)),
                  ("check /rom", _mpremote(port, "exec", "import os; print(sorted(os.listdir('/rom')))"))]
    steps.append(("reset", _mpremote(port, "reset")))
    return steps


def _run(cmd, what, timeout=600):
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, errors="replace", timeout=timeout)
    except subprocess.TimeoutExpired:
        raise DdrError("%s timed out after %d s: is the board connected, and at its REPL?" % (what, timeout)) from None
    out = p.stdout + p.stderr
    if p.returncode != 0:
        lines = [line.strip() for line in out.strip().splitlines() if line.strip()] or ["exit %d" % p.returncode]
        # esptool ends with hints; the cause is on its "A fatal error occurred" line (mpremote: the last line)
        cause = [line for line in lines if "fatal error" in line.lower() or line.startswith("mpremote:")]
        raise DdrError("%s failed: %s" % (what, (cause or lines)[-1]))
    return out


def flash(port, firmware, dry_run=False, say=print, baud=BAUD, flash_mode=None):
    size, frozen = check_firmware(firmware)
    cmds = flash_commands(port, firmware, baud, flash_mode)
    least = MIN_FLASH_MB if frozen is None else FROZEN_MIN_FLASH_MB[frozen]
    kind = "with ROMFS support" if frozen is None else "with the %s's firmware frozen in" % frozen
    if dry_run:
        say("# %s: %d bytes, an ESP8266 MicroPython image %s" % (firmware, size, kind))
        for c in cmds:
            say(" ".join(_quote(a) for a in c))
        return cmds
    out = _run(cmds[0], "reading the board's flash size")
    m = _SIZE.search(out)
    if not m:
        raise DdrError("esptool did not report the flash size: is %s an ESP8266?" % port)
    flash_size = m.group(1)
    mb = re.match(r"(\d+)MB$", flash_size)
    if not mb or int(mb.group(1)) < least:
        raise DdrError("the board has %s of flash; %s needs at least %d MB (docs/memory.md: smaller boards are not "
                       "supported)" % (flash_size, "FLASH_2M_ROMFS" if frozen is None else "this build", least))
    say("flash: %s; erasing" % flash_size)
    _run(cmds[1], "erasing the flash")
    say("writing %s (%d bytes)" % (firmware, size))
    _run(cmds[2], "writing the firmware")
    say("done: the board boots MicroPython; next: ddr deploy %s --port %s" % (
        "slave|master" if frozen is None else frozen + " --frozen", port))
    return cmds


def deploy(board, port, dry_run=False, say=print, settings=None, frozen=False):
    from ddr import romfs

    if settings is not None:
        check_settings(board, settings)
    # (frozen: no image to build, which could refuse a firmware too big for the ROMFS partition; main.py as shipped)
    image = None if frozen else romfs.build(board)
    main = romfs.fs_main(board) if frozen else _main_py(image)
    steps = deploy_commands(port, image, settings, board if frozen else None, main)
    if dry_run:
        what = "%s: %d bytes (built)" % (image.path, image.size) if image is not None else \
            "the %s's firmware frozen into the board's MicroPython (ddr firmware): main.py only" % board
        say("# %s; the board must be at its REPL (GPIO16 jumper fitted at reset)" % what)
        for _, c in steps:
            say(" ".join(_quote(a) for a in c))
        return steps
    for step, cmd in steps:
        if step == "query":
            out = _run(cmd, "asking the board for its ROMFS partition (fit the GPIO16 jumper and reset, docs/pins.md)",
                       timeout=30)
            m = _ROMFS.search(out)
            if not m:
                raise DdrError("the board has no ROMFS partition: flash the FLASH_2M_ROMFS firmware (ddr flash), or, if it "
                               "runs a build with the %s frozen in (ddr firmware), deploy with --frozen" % board)
            if image.size > int(m.group(1)):
                raise DdrError("%s is %d bytes, more than the board's %s-byte ROMFS partition" % (
                    image.path, image.size, m.group(1)))
        elif step == "check main.py":
            want = hashlib.sha256(Path(main).read_bytes()).hexdigest()
            if want not in _run(cmd, "checking main.py"):
                raise DdrError("main.py on the board does not match %s: deploy again" % main)
        elif step == "check settings":
            want = hashlib.sha256(Path(settings).read_bytes()).hexdigest()
            if want not in _run(cmd, "checking master.json"):
                raise DdrError("master.json on the board does not match %s: deploy again" % settings)
        elif step == "check image":
            want = hashlib.sha256(image.path.read_bytes()).hexdigest()
            if want not in _run(cmd, "reading the image back"):
                raise DdrError("the ROMFS image on the board does not match %s: deploy again" % image.path)
        elif step == "check frozen":
            out = _run(cmd, "asking the board for its frozen firmware (fit the GPIO16 jumper and reset, docs/pins.md)",
                       timeout=30)
            if "frozen: none" in out or "frozen: " not in out:
                raise DdrError("the board's MicroPython has not the %s's firmware frozen in: flash the build `ddr "
                               "firmware %s` makes (ddr flash), or deploy without --frozen" % (board, board))
            if "frozen: unstamped" in out:
                raise DdrError("the board's frozen %s has no build stamp (a build older than `ddr firmware`'s): build "
                               "it again (ddr firmware %s) and flash it" % (board, board))
            if "frozen: " + romfs.source_digest(board) not in out:
                raise DdrError("the board's frozen %s was built from other sources than firmware/ now holds: build "
                               "it again (ddr firmware %s) and flash it" % (board, board))
        elif step == "check /rom":
            listing = _run(cmd, "listing /rom")
            if "'%s'" % board not in listing:
                raise DdrError("the board's /rom does not hold the %s package after the deploy: %s" % (
                    board, listing.strip().splitlines()[-1] if listing.strip() else "empty"))
        else:
            say(_SAY[step])
            _run(cmd, _SAY[step])
    say("done: %s deployed (%s, main.py checked); remove the GPIO16 jumper and reset to run it"
        % (board, "frozen firmware" if frozen else "%d bytes of image" % image.size))
    return steps


def _quote(arg):
    if arg and all(c.isalnum() or c in "-_./:=+@%" for c in arg):
        return arg
    return "'" + arg.replace("'", "'\\''") + "'"
