# The OLED status page on the real MicroPython toolchain (tests/upy/oled_page.py under the unix port): its pixels for
# known states (the panel's RAM) and a drawing by every framebuf call are the CPython stand-in's (sim/cpython/framebuf.py), step()
# does not allocate under heap_lock, and the heap the page takes (docs/oled.md; `pytest -s` prints it).
import binascii
import re
import sys

from ddr import romfs
from test_micropython import FIRMWARE, ROOT, run, tool

sys.path.insert(0, str(ROOT / "tests" / "firmware"))
from oled_rig import D, KNOWN, known, refreshed, scribble  # noqa: E402

# unix-port bytes of the page's own objects (not the display's page buffer): 1,952 measured here (3,008 when the
# page drew into the driver's whole-screen framebuffer through a FrameBuffer per text row)
PAGE_BOUND = 2000


def upy_page():
    env = {"MICROPYPATH": "%s:%s:%s" % (FIRMWARE, ROOT, ROOT / "tests" / "firmware")}
    code, out = run([tool("micropython"), str(ROOT / "tests/upy/oled_page.py")], env)
    assert code == 0, out[-3000:]
    return out


def test_the_stand_in_draws_the_real_framebufs_pixels_and_step_does_not_allocate():
    import framebuf  # the stand-in (oled_rig imported sim.oled_display, which put it on the path)

    assert "sim/cpython" in framebuf.__file__.replace("\\", "/")
    out = upy_page()
    for state in KNOWN:
        real = re.search(r"oled_page pixels %s: ([0-9a-f]+)" % state, out).group(1)
        panel = D.SimI2c()
        refreshed(known(state), panel)
        assert binascii.unhexlify(real) == bytes(panel.ram), state
    real = re.search(r"oled_page scribble: ([0-9a-f]+)", out).group(1)
    assert binascii.unhexlify(real) == bytes(scribble(framebuf))
    m = re.search(r"oled_page alloc: ok lines=(\d+) pages=(\d+) draws=(\d+)", out)
    assert m and int(m.group(1)) == 3 * 3 * 16 and int(m.group(2)) > 16 and m.group(2) == m.group(3), out  # 16 half
    # lines a refresh, each changed one drawn and sent
    display, page = (int(v) for v in re.search(r"oled_page heap: display=(\d+) page=(\d+)", out).groups())
    scale = romfs.UNIX_PER_BOARD
    print("\nOLED heap, unix port -> board (/%.2f): page %d -> %.0f, display stand-in %d -> %.0f"
          % (scale, page, page / scale, display, display / scale))
    assert display >= 128 and page <= PAGE_BOUND
