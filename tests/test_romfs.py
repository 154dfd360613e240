# The slave as it ships: a ROMFS image built from its manifest (`make romfs`), inside the FLASH_2M_ROMFS partition,
# from which the unix port starts the whole slave, within the board's heap. A missing tool fails, never skips.
import os
import subprocess

import pytest

from ddr import romfs
from ddr.errors import DdrError
from test_micropython import ROOT, tool

XTENSA = 9  # py/persistentcode.h: MP_NATIVE_ARCH_XTENSA, in the top six bits of an .mpy's third byte


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    for name in ("mpy-cross", "mpremote", "micropython"):
        tool(name)
    return romfs.build("slave", tmp_path_factory.mktemp("romfs"))


def listing(path):
    """{path under /rom: bytes} as the unix port sees the image through vfs.VfsRom."""
    p = subprocess.run([tool("micropython"), str(ROOT / "tests/upy/romfs_list.py"), str(path)], capture_output=True,
                       text=True, timeout=60, env=dict(os.environ, MICROPYPATH=""))
    assert p.returncode == 0, p.stdout + p.stderr
    lines = p.stdout.split("\n")
    files = dict((a, int(b)) for a, b in (s.split() for s in lines if s.startswith("/rom/")))
    assert "files %d" % len(files) in lines
    return files


def test_the_image_fits_the_flash_2m_romfs_partition(image):
    # ports/esp8266/boards/esp8266_2MiB_ROMFS.ld: FLASH_ROMFS : org = 0x402b0000, len = 320K
    assert romfs.PARTITION_BYTES == 327680
    data = image.path.read_bytes()
    assert data[:3] == romfs.HEADER and len(data) == image.size
    assert image.size <= romfs.PARTITION_BYTES
    print("ROMFS image: %d bytes, %.1f %% of the partition" % (image.size, 100.0 * image.size / romfs.PARTITION_BYTES))


def test_the_image_holds_what_the_manifest_ships_and_nothing_else(image, tmp_path):
    pairs = romfs.manifest("slave")
    expected = {"/rom/" + dst[:-3] + ".mpy" for _, dst in pairs if dst not in romfs.FS_FILES}
    files = listing(image.path)
    assert set(files) == expected
    assert files == {"/rom/" + p: n for p, n in image.entries}
    # main.py goes to the board's filesystem (the board runs /main.py, never /rom/main.py), unchanged
    assert [dst for _, dst in image.fs_files] == ["main.py"]
    src = dict((d, s) for s, d in pairs)["main.py"]
    assert image.fs_files[0][0].read_bytes() == (romfs.FIRMWARE / src).read_bytes()
    # built for the board: any native code is xtensa; and the image does not depend on where it was built
    stage = tmp_path / "stage"
    romfs.stage("slave", stage)
    for f in stage.rglob("*.mpy"):
        head = f.read_bytes()[:3]
        assert head[:2] == b"M\x06" and head[2] >> 2 in (0, XTENSA), (f, head)
    again = romfs.build("slave", tmp_path / "again")
    assert again.path.read_bytes() == image.path.read_bytes()


def test_the_unix_port_starts_the_whole_slave_from_the_image(image, tmp_path):
    # heap_slave.py mounts the image at /rom, makes it the only entry of sys.path (MICROPYPATH holds board_fakes
    # only) and checks that every firmware module's __file__ is under /rom/
    twin = romfs.build("slave", tmp_path, romfs.UNIX_ARCH)
    if twin.path.read_bytes() == image.path.read_bytes():
        print("the unix port runs the very image that ships (no native code)")
    fig = romfs.heap_use("romfs", what="node", image=twin.path)
    assert fig["modules"] >= 12 and fig["ticks"] >= 1990, fig
    assert fig["image_heap"] >= image.size
    # ... and it runs in the board's heap: 30 KB free after boot, at the unix port's scale
    size = romfs.board_heapsize(fig)
    board = romfs.heap_use("romfs", what="node", heapsize=size, image=twin.path)
    assert board["free0"] <= romfs.FREE_AFTER_BOOT * romfs.UNIX_PER_BOARD + 512, board
    print("whole slave from ROMFS: runs with %d bytes free at the start (-X heapsize=%d), i.e. %.0f at board scale"
          % (board["free0"], size, board["free0"] / romfs.UNIX_PER_BOARD))


def test_the_whole_slave_from_the_image_uses_at_most_18_kb_at_board_scale():
    # the image's own bytes and the floats the 64-bit port boxes (the ESP8266 keeps them inside the object) left out
    fig = romfs.heap_use("romfs", what="node")
    used = max(fig["used_built"], fig["used_peak"]) - fig["float_bytes"]
    print("whole slave from ROMFS: %d bytes once built, %d at the collected peak, %d of them boxed floats, %d "
          "uncollected low water (unix port, the image's %d bytes left out); %d at board scale (/%.2f) against %d"
          % (fig["used_built"], fig["used_peak"], fig["float_bytes"], fig["low_water"], fig["image_heap"],
             fig["board_bytes"], romfs.UNIX_PER_BOARD, romfs.BUDGET))
    print("  cross-check, the qstr pools computed for the board (%d names: %d B) instead of the run's (%d B scaled): "
          "%d" % (fig["names"], fig["board_pool_bytes"], fig["unix_pool_bytes"], fig["board_bytes_pools"]))
    assert used <= romfs.BUDGET * romfs.UNIX_PER_BOARD
    assert fig["board_bytes"] <= romfs.BUDGET
    assert fig["names"] <= 620  # the board's pools' room before a 640-entry one (tests/test_master_upy.py, POOL_ROOM)


@pytest.mark.parametrize("what", ["directory", "64-bit port"])
def test_ddr_micropython_must_be_the_build_configured_like_the_board(tmp_path, monkeypatch, what):
    # its figures are taken unscaled: any other interpreter's would be 1.55x the board's, or nothing
    path = str(tmp_path) if what == "directory" else tool("micropython")
    monkeypatch.setattr(romfs, "BOARD_LIKE", path)
    monkeypatch.setattr(romfs, "_CHECKED", [])
    with pytest.raises(DdrError) as e:
        romfs.interpreter()
    assert "not the 32-bit build configured like the board" in str(e.value) and "\n" not in str(e.value)
