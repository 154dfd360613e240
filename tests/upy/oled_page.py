# Run under the MicroPython unix port (MICROPYPATH: firmware, the repository root, tests/firmware): the OLED status
# page on the real framebuf. Prints, for tests/test_oled_upy.py: the panel's pixels for each known state and the
# stand-in-exercising drawing (hex), the heap the page takes, and whether step() allocates under heap_lock.
import gc
import micropython
import binascii

import framebuf
from oled_rig import D, KNOWN, known, refreshed, scribble
from master import oled

# heap: the display stand-in made one page high as build() makes it (its 128-byte page buffer: the driver's own on
# the board), then the page on it
bus = D.QuietI2c()
gc.collect()
free0 = gc.mem_free()
display = D.SimDisplay(128, 8, bus)
gc.collect()
free1 = gc.mem_free()
pages = oled.I2cPages(bus, display)
page = oled.StatusPage(display, pages.show, pages.reinit, oled.PERIOD_MS,
                       oled.MOVING_PERIOD_MS)
gc.collect()
free2 = gc.mem_free()
print("oled_page heap: display=%d page=%d" % (free0 - free1, free1 - free2))


# step() under heap_lock, after construction: three refreshes of every known state in turn (a goal changing kind,
# the host link appearing and going; "running" on the moving period)
def locked(page, nodes, units):
    micropython.heap_lock()
    try:
        for n in nodes:  # (each on its own clock: the page waits for its next refresh on each)
            target = page.refreshes + 3
            while page.refreshes < target:
                u = page.step(n)
                units[u] += 1
                if u == oled.NOTHING:
                    n.clock.advance_to(n.clock.now_us + 100000)
        ok = True
    except MemoryError:
        ok = False
    micropython.heap_unlock()
    return ok


units = [0, 0, 0, 0]
ok = locked(page, [known(s) for s in KNOWN], units)
print("oled_page alloc: %s lines=%d pages=%d draws=%d nothing=%d" % ("ok" if ok else "ALLOCATES", units[1],
                                                                      units[2], units[3], units[0]))

for state in KNOWN:
    panel = D.SimI2c()
    refreshed(known(state), panel)
    print("oled_page pixels %s: %s" % (state, binascii.hexlify(panel.ram).decode()))
print("oled_page scribble: %s" % binascii.hexlify(scribble(framebuf)).decode())

