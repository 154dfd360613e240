# The master on the real MicroPython toolchain: its boot and main loop on the fake board (sim/upy_board), its ROMFS
# image, its heap at board scale with a MAX_POINTS-vertex path goal, its link paths without allocation, and the type check
# of its board files against the ESP8266 stubs. A missing tool fails, never skips. docs/memory.md, "Master", reads
# the figures (`pytest -s` prints them).
import os
import re
import subprocess
import sys

import pytest

from ddr import romfs
from master.paths import MAX_POINTS
from test_board_paths import changes, tables
from test_micropython import FIRMWARE, ROOT, run, tool

MAIN = str(ROOT / "firmware/master/main.py")
BOARD_RUN = str(ROOT / "tests/upy/master_board_run.py")
# The whole master from ROMFS at board scale, floats left out (docs/memory.md, "Master"), following a path of
# MAX_POINTS vertices: about 17.5 KiB without Wi-Fi or a display, about 30.7 KiB with the host link and the OLED.


def board_run(tmp_path, what, settings=None):
    if settings is not None:
        (tmp_path / "master.json").write_text(settings)
    env = dict(os.environ, MICROPYPATH="%s:%s" % (ROOT / "sim/upy_board", FIRMWARE))
    p = subprocess.run([tool("micropython"), "-X", "heapsize=480k", BOARD_RUN, what, MAIN], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, (p.stdout + p.stderr)[-4000:]
    return p.stdout


def heartbeat_gaps(out):
    m = re.search(r"gaps_ms=([-\d,]*)", out)
    return [int(g) for g in m.group(1).split(",") if g]


def test_the_jumper_leaves_the_repl_on_uart0(tmp_path):
    assert "master_board_run escape: ok" in board_run(tmp_path, "escape")


def test_the_board_boots_onto_the_slave_link_with_its_settings_file(tmp_path):
    # the node's loop rate shows in its HEARTBEATs: every 10 ticks, 200 ms at the default 50 Hz
    for settings, gap in ((None, 200), ('{"loop_hz": 25}', 400), ('{"loop_hz": 25, "nonsense": 1}', 200), ("{", 200),
                          ('{"loop_hz": 25.0}', 200)):  # (a float loop rate is refused: the defaults)
        d = tmp_path / str(len(os.listdir(tmp_path)))
        d.mkdir()
        out = board_run(d, "settings", settings)
        assert "master_board_run settings: ok" in out, out
        gaps = heartbeat_gaps(out)
        assert gaps and set(gaps) == {gap}, (settings, out)


def test_a_stray_ctrl_c_costs_a_second_of_silence_then_a_new_node(tmp_path):
    out = board_run(tmp_path, "faults")
    assert "master_board_run faults: ok" in out, out
    gaps = heartbeat_gaps(out)
    assert gaps.count(200) == len(gaps) - 1  # the one other gap: the new node's uptime starting again


def test_the_board_joins_wifi_and_serves_the_host_link_with_its_key(tmp_path):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]  # a free port (freed again for the board to take)
    s.close()
    (tmp_path / "wifi.json").write_text('{"ssid": "workshop", "password": "secret123"}')
    (tmp_path / "host.key").write_text("ab" * 32 + "\n")
    out = board_run(tmp_path, "wifi", '{"host_port": %d}' % port)
    assert "master_board_run wifi: ok" in out, out


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    for name in ("mpy-cross", "mpremote", "micropython"):
        tool(name)
    return romfs.build("master", tmp_path_factory.mktemp("romfs"))


def test_the_master_image_holds_what_its_manifest_ships(image):
    pairs = romfs.manifest("master")
    listed = {dst for _, dst in pairs}
    # every master module ships, and the codec it imports
    for f in sorted((FIRMWARE / "master").glob("*.py")):
        if f.name != "manifest.py":
            assert ("master/" + f.name if f.name != "main.py" else "main.py") in listed, f
    assert {"common/__init__.py", "common/frame.py", "common/messages.py"} <= listed
    p = subprocess.run([tool("micropython"), str(ROOT / "tests/upy/romfs_list.py"), str(image.path)],
                       capture_output=True, text=True, timeout=60, env=dict(os.environ, MICROPYPATH=""))
    assert p.returncode == 0, p.stdout + p.stderr
    files = {s.split()[0] for s in p.stdout.split("\n") if s.startswith("/rom/")}
    assert files == {"/rom/" + dst[:-3] + ".mpy" for _, dst in pairs if dst not in romfs.FS_FILES}
    assert [dst for _, dst in image.fs_files] == ["main.py"] and image.size <= romfs.PARTITION_BYTES
    print("master ROMFS image: %d bytes, %.1f %% of the partition" % (image.size, 100.0 * image.size
                                                                      / romfs.PARTITION_BYTES))


def _figures(what, title):
    for name in ("mpy-cross", "mpremote", "micropython"):
        tool(name)
    fig = romfs.heap_use("romfs", "master", what)
    scale = romfs.UNIX_PER_BOARD
    print("\n%s from ROMFS: unix bytes used (of them boxed floats) -> board scale (floats out, /%.2f)" % (title, scale))
    for label, used, floats in (("modules", "used_modules", "float_bytes_modules"),
                                ("  + the node, the settings' modules still loaded (the boot)", "used_boot",
                                 "float_bytes_boot"),
                                ("modules + node", "used_node", "float_bytes_node"),
                                ("  while a MAX_POINTS-vertex circle is built", "used_path", "float_bytes_path"),
                                ("modules + node + MAX_POINTS-vertex path goal", "used_built", "float_bytes_built"),
                                ("peak while following it", "used_peak", "float_bytes"),
                                ("  while a new one is built, the old one running (a host's)", "used_replan",
                                 "float_bytes_replan")):
        if fig[used]:
            print("  %s: %d (%d) -> %.0f" % (label, fig[used], fig[floats], (fig[used] - fig[floats]) / scale))
    print("  cross-check, the qstr pools computed for the board (%d names: %d B) instead of the run's (%d B "
          "scaled): %d" % (fig["names"], fig["board_pool_bytes"], fig["unix_pool_bytes"], fig["board_bytes_pools"]))
    return fig


@pytest.fixture(scope="module")
def figures():
    """The master as it runs with Wi-Fi and a display: the host link (one client streaming) and the OLED page."""
    return _figures("node", "whole master with Wi-Fi and the OLED")


@pytest.fixture(scope="module")
def wired():
    """The master without Wi-Fi or a display."""
    return _figures("node-wired", "whole master, no Wi-Fi, no display")


# The master with Wi-Fi and the OLED from ROMFS, measured (docs/memory.md, "Master"): about 30.7 KB at board scale by
# the 1.55 rule (28.9 KB on a 32-bit build configured like the board), against the 18 KB goal and the ~30-35 KB the
# board has free after boot. Frozen into its MicroPython build it needs 17.2 KB there, inside the goal: so a master
# with Wi-Fi ships frozen (`ddr firmware master`), which CI cannot measure (the 32-bit build needs MicroPython's
# source). The ROMFS figure is held here so it does not grow; its 18 KB goal stays a strict expected failure.
WIFI_OLED_BOUND = 31 * 1024
# The board's qstr pools hold 20 + 40 + 80 + 160 + 320 = 620 names; the 621st takes a pool of 640 entries (4.5 KB,
# romfs.board_qstr_pools). The count here is the unix port's, which overstates the board's by the names the
# ESP8266 firmware has built in and the unix port has not (about 40: docs/memory.md): a margin, not a target.
POOL_ROOM = 620


def test_the_whole_master_with_a_path_goal_loads_runs_and_stays_under_its_bound(figures):
    fig = figures
    # 19 modules at the boot; config and store dropped once the node is built (board.unload_settings)
    assert fig["modules_boot"] == 19 and fig["modules"] == 17, fig
    assert fig["path_n"] == MAX_POINTS and fig["ticks"] >= 250, fig
    assert fig["image_heap"] > 0 and fig["helper"] > 0
    assert fig["used_modules"] < fig["used_node"] < fig["used_built"] <= fig["used_peak"], fig
    assert fig["board_bytes"] <= WIFI_OLED_BOUND, fig


def test_the_masters_names_fit_the_qstr_pools_the_board_makes_before_its_640_entry_one(figures, wired):
    assert figures["names"] <= POOL_ROOM and wired["names"] < figures["names"], (figures["names"], wired["names"])
    assert figures["board_pool_bytes"] == romfs.board_qstr_pools(POOL_ROOM) == 4496


@pytest.mark.xfail(strict=True, reason="from ROMFS the master with Wi-Fi and the OLED needs about 30.7 KB at board "
                                       "scale, over the 18 KB goal; it ships frozen (17.2 KB: docs/memory.md)")
def test_the_whole_master_with_wifi_and_the_oled_uses_at_most_18_kb_at_board_scale(figures):
    assert figures["board_bytes"] <= romfs.BUDGET


def test_the_master_without_wifi_or_display_uses_at_most_18_kb_at_board_scale(wired):
    assert wired["modules_boot"] == 15 and wired["modules"] == 13, wired
    assert wired["path_n"] == MAX_POINTS and wired["ticks"] >= 250, wired
    assert wired["board_bytes"] <= romfs.BUDGET, wired
    assert (wired["used_path"] - wired["float_bytes_path"]) / romfs.UNIX_PER_BOARD <= romfs.BUDGET, wired


def test_the_slave_link_paths_do_not_allocate():
    env = {"MICROPYPATH": "%s:%s:%s" % (ROOT / "tests/upy", FIRMWARE, ROOT)}  # (ROOT: sim/'s display fake)
    code, out = run([tool("micropython"), "-X", "heapsize=524288", str(ROOT / "tests/upy/heap_master.py"), "alloc"],
                    env)
    assert code == 0, out[-3000:]
    # Parser.pump of TELEMETRY, SlaveLink.receive of HEARTBEAT and ACK, send_speed and send_heartbeat: heap_lock
    assert "heap_master alloc: ok" in out and "heap_master passes: ok" in out, out[-3000:]
    maps = tables(out)
    assert len(maps) == 2 + 2 * 3, len(maps)
    # SlaveLink.receive of a TELEMETRY frame: its two measured speeds become floats, the only blocks it may leave
    made = changes(maps[0], maps[1])
    assert made == {(".", "F"): 2}, made
    # whole main-loop passes in IDLE, ARMED and RUNNING (the position loop on a 250-vertex circle): floats only,
    # which the ESP8266 keeps inside the object
    windows = re.findall(r"heap_master window (\w+): passes=(\d+) ticks=(\d+) allocating=(\d+)", out)
    assert [w[0] for w in windows] == ["IDLE", "ARMED", "RUNNING"], windows
    for k, (mode, passes, ticks, allocating) in enumerate(windows):
        made = changes(maps[2 + 2 * k], maps[3 + 2 * k])
        assert set(made) == {(".", "F")}, (mode, made)
        print("%s: %s passes (%s ticks), %s of them allocating: %d floats, nothing else"
              % (mode, passes, ticks, allocating, made[(".", "F")]))


def test_the_master_type_checks_against_the_esp8266_stubs():
    if not (ROOT / ".venv/stubs/machine.pyi").exists():
        pytest.fail("ESP8266 stubs missing: run `make`")
    code, out = run([sys.executable, "-m", "mypy", "--config-file", "mypy.ini", "master"], cwd=FIRMWARE)
    assert code == 0, out
