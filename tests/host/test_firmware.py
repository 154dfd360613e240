# ddr firmware without Docker: the checks on the MicroPython checkout and the folders the container sees, the manifest
# it writes, and the dry run's command lines.
import pytest

from ddr import firmware, romfs
from ddr.cli import main
from ddr.errors import DdrError


def checkout(tmp_path, minor="28"):
    src = tmp_path / "micropython"
    (src / "py").mkdir(parents=True)
    (src / "ports" / "esp8266").mkdir(parents=True)
    (src / "ports" / "esp8266" / "Makefile").write_text("")
    (src / "py" / "mpconfig.h").write_text("#define MICROPY_VERSION_MAJOR 1\n#define MICROPY_VERSION_MINOR %s\n"
                                           % minor)
    return src


def test_the_dry_run_writes_the_manifest_and_prints_the_three_builds(tmp_path):
    src = checkout(tmp_path)
    said = []
    cmds = firmware.build("master", src, dry_run=True, say=said.append, home="/", uid=1000)
    manifest = romfs.BUILD / "master-frozen-manifest.py"
    text = manifest.read_text()
    assert 'include("$(BOARD_DIR)/manifest_2MiB.py")' in text  # the port's, with the frozen ssd1306 driver
    assert 'module("master/host_link.py", base_path=' in text and "main.py" not in text.split("\n", 1)[1]
    port = src / "ports" / "esp8266"
    assert cmds == [["make", "-C", str(port), "submodules"],
                    ["docker", "run", "--rm", "-v", "/:/", "-u", "1000", "-w", str(src), firmware.IMAGE, "make", "-C",
                     "mpy-cross"],
                    ["docker", "run", "--rm", "-v", "/:/", "-u", "1000", "-w", str(port), firmware.IMAGE, "make", "-j",
                     "BOARD=ESP8266_GENERIC", "FROZEN_MANIFEST=%s" % manifest.resolve()]]
    assert said[0].endswith(str(port / "build-ESP8266_GENERIC" / "firmware.bin")) and len(said) == 4


def test_the_slave_is_built_for_1_mb_boards(tmp_path):
    src = checkout(tmp_path)
    cmds = firmware.build("slave", src, dry_run=True, say=lambda s: None, home="/", uid=0)
    assert "BOARD_VARIANT=FLASH_1M" in cmds[-1]
    assert firmware.output("slave", src).parent.name == "build-ESP8266_GENERIC-FLASH_1M"


@pytest.mark.parametrize("setup, words", [
    (lambda p: p, "not a MicroPython source tree"),
    (lambda p: checkout(p, "27"), "is MicroPython 1.27; the boards run v1.28.0"),
])
def test_a_wrong_checkout_is_one_line(tmp_path, capsys, setup, words):
    src = setup(tmp_path)
    assert main(["firmware", "master", "--micropython", str(src), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_both_folders_must_be_where_the_container_can_see_them(tmp_path):
    src = checkout(tmp_path)
    with pytest.raises(DdrError) as e:
        firmware.build("master", src, dry_run=True, say=lambda s: None, home=tmp_path / "elsewhere")
    assert "must be under" in str(e.value) and "container" in str(e.value)


def test_a_path_with_a_space_is_refused_before_anything_runs(tmp_path):
    src = checkout(tmp_path / "my robot")
    with pytest.raises(DdrError) as e:
        firmware.build("master", src, dry_run=True, say=lambda s: None, home="/")
    assert "space" in str(e.value)


def test_the_frozen_manifest_freezes_the_sources_digest(tmp_path):
    text = romfs.frozen_manifest("master", tmp_path)
    stamp = tmp_path / "frozen-master" / "master" / "_build.py"
    assert 'module("master/_build.py", base_path="frozen-master")' in text
    assert "DIGEST = %r" % romfs.source_digest("master") in stamp.read_text()
    assert romfs.source_digest("master") != romfs.source_digest("slave")
