# ddr flash and ddr deploy without a board: the image checks, the dry runs' command lines, and the real runs against
# stand-ins for esptool and mpremote that log their arguments and answer as the tools do.
import hashlib
import json
import sys

import pytest

from ddr import deploy
from ddr.cli import main
from ddr.errors import DdrError


def firmware(tmp_path, body=b"MicroPython ESP module with ESP8266 VfsRom", size=600 * 1024, magic=b"\xe9",
             entry=b"\x10\x40"):
    """An image with the ESP8266 v1 header's magic and an entry point in its instruction RAM (0x4010xxxx)."""
    p = tmp_path / "fw.bin"
    head = magic + b"\x03\x02\x40\x04\x00" + entry
    p.write_bytes(head + body + b"\xff" * (size - len(head) - len(body)))
    return p


@pytest.fixture
def fake_tools(tmp_path, monkeypatch):
    """esptool and mpremote stand-ins: each call appends its argv to calls.json; answers come from answers.json."""
    log = tmp_path / "calls.json"
    answers = tmp_path / "answers.json"
    log.write_text("[]")
    answers.write_text("{}")
    script = tmp_path / "fake_tool.py"
    script.write_text(
        "import json, sys\n"
        "log, answers = sys.argv[1], sys.argv[2]\n"
        "calls = json.load(open(log)); calls.append(sys.argv[3:]); json.dump(calls, open(log, 'w'))\n"
        "a = json.load(open(answers))\n"
        "for key, out in a.items():\n"
        "    if key in ' '.join(sys.argv[3:]):\n"
        "        print(out)\n"
        "        break\n")
    wrappers = {}
    for name in ("esptool", "mpremote"):
        w = tmp_path / name
        w.write_text("#!/bin/sh\nexec %s %s %s %s %s \"$@\"\n" % (sys.executable, script, log, answers, name))
        w.chmod(0o755)
        wrappers[name] = str(w)
    monkeypatch.setattr(deploy, "tool", lambda name: wrappers[name])

    def calls():
        return json.loads(log.read_text())

    def answer(kv):
        answers.write_text(json.dumps(kv))

    return calls, answer


def test_the_dry_run_prints_the_esptool_commands_and_runs_nothing(tmp_path, capsys, fake_tools):
    calls, _ = fake_tools
    fw = firmware(tmp_path)
    assert main(["flash", "--port", "/dev/ttyUSB0", "--firmware", str(fw), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()[1:]
    tail = [" ".join(line.split()[1:]) for line in lines]
    assert tail == ["--chip esp8266 --port /dev/ttyUSB0 flash-id",
                    "--chip esp8266 --port /dev/ttyUSB0 erase-flash",
                    "--chip esp8266 --port /dev/ttyUSB0 --baud 460800 write-flash --flash-size detect 0 %s" % fw]
    assert calls() == []


@pytest.mark.parametrize("kw, words", [
    ({"magic": b"\x00"}, "not an ESP8266 firmware image"),
    ({"entry": b"\x08\x40"}, "not an ESP8266 firmware image"),  # an ESP32's entry point
    ({"size": 1000}, "not an ESP8266 firmware image"),
    ({"body": b"ESP module VfsRom"}, "not a MicroPython firmware"),
    ({"body": b"MicroPython ESP module with ESP8266"}, "no ROMFS support"),
])
def test_images_that_are_not_the_romfs_firmware_are_refused(tmp_path, kw, words):
    with pytest.raises(DdrError) as e:
        deploy.check_firmware(firmware(tmp_path, **kw))
    assert words in str(e.value) and deploy.FIRMWARE_URL in str(e.value) and "\n" not in str(e.value)


def test_a_missing_image_is_one_line(tmp_path, capsys):
    assert main(["flash", "--port", "/dev/ttyUSB0", "--firmware", str(tmp_path / "no.bin")]) == 2
    err = capsys.readouterr().err
    assert "cannot read the firmware" in err and err.count("\n") == 1


def test_flash_checks_the_flash_size_then_erases_and_writes(tmp_path, fake_tools):
    calls, answer = fake_tools
    fw = firmware(tmp_path)
    answer({"flash-id": "Detected flash size: 4MB"})
    deploy.flash("/dev/ttyUSB0", fw, say=lambda s: None)
    assert [c[-1] for c in calls()] == ["flash-id", "erase-flash", str(fw)]
    assert all(c[:5] == ["esptool", "--chip", "esp8266", "--port", "/dev/ttyUSB0"] for c in calls())


@pytest.mark.parametrize("size", ["1MB", "512KB", "Unknown"])
def test_a_board_with_less_than_2_mb_of_flash_is_not_erased(tmp_path, fake_tools, size):
    calls, answer = fake_tools
    answer({"flash-id": "Detected flash size: %s" % size})
    with pytest.raises(DdrError) as e:
        deploy.flash("/dev/ttyUSB0", firmware(tmp_path), say=lambda s: None)
    assert "%s of flash" % size in str(e.value) and len(calls()) == 1


def test_deploy_dry_run_builds_the_image_and_prints_the_mpremote_commands(capsys, fake_tools):
    calls, _ = fake_tools
    assert main(["deploy", "slave", "--port", "/dev/ttyUSB1", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "build/romfs/slave.romfs" in out and "romfs deploy" in out and ":main.py" in out and "reset" in out
    assert calls() == []


def test_deploy_runs_every_step_and_checks_main_py(fake_tools):
    from ddr.romfs import BUILD

    calls, answer = fake_tools
    deploy.deploy("master", "/dev/ttyUSB1", dry_run=True, say=lambda s: None)  # builds the image and main.py
    digest = hashlib.sha256((BUILD / "master-fs" / "main.py").read_bytes()).hexdigest()
    image = hashlib.sha256((BUILD / "master.romfs").read_bytes()).hexdigest()
    answer({"romfs query": "ROMFS0 partition has size 327680 bytes (80 blocks of 4096 bytes each)",
            "sha256sum": digest, "hashlib": image, "listdir('/rom')": "['common', 'master']"})
    deploy.deploy("master", "/dev/ttyUSB1", say=lambda s: None)
    steps = [c[3:5] for c in calls()]  # (after the tool's name, "connect" and the port)
    assert all(c[:3] == ["mpremote", "connect", "/dev/ttyUSB1"] for c in calls())
    assert steps == [["romfs", "query"], ["exec", steps[1][1]], ["romfs", "deploy"], ["fs", "cp"],
                     ["sha256sum", ":main.py"], ["exec", steps[5][1]], ["exec", steps[6][1]], ["reset"]]
    assert "slave" in steps[1][1] and "boot.py" in steps[1][1]  # old firmware folders and boot.py go


def test_an_image_that_did_not_arrive_intact_is_an_error(fake_tools):
    from ddr.romfs import BUILD

    calls, answer = fake_tools
    deploy.deploy("slave", "/dev/ttyUSB1", dry_run=True, say=lambda s: None)
    digest = hashlib.sha256((BUILD / "slave-fs" / "main.py").read_bytes()).hexdigest()
    answer({"romfs query": "ROMFS0 partition has size 327680 bytes", "sha256sum": digest, "hashlib": "0" * 64})
    with pytest.raises(DdrError) as e:
        deploy.deploy("slave", "/dev/ttyUSB1", say=lambda s: None)
    assert "ROMFS image on the board does not match" in str(e.value)


def test_a_board_without_a_romfs_partition_is_told_to_flash(fake_tools):
    calls, answer = fake_tools
    answer({"romfs query": "ROMFS is not enabled on this device"})
    with pytest.raises(DdrError) as e:
        deploy.deploy("slave", "/dev/ttyUSB1", say=lambda s: None)
    assert "ddr flash" in str(e.value) and "--frozen" in str(e.value) and len(calls()) == 1


def test_the_deploy_dry_run_prints_exactly_the_command_lines(capsys, fake_tools):
    from ddr import romfs

    assert main(["deploy", "slave", "--port", "/dev/ttyUSB1", "--dry-run"]) == 0
    out = capsys.readouterr().out
    image = romfs.BUILD / "slave.romfs"
    mp = deploy.tool("mpremote")
    steps = deploy.deploy_commands("/dev/ttyUSB1", romfs.build("slave"))
    assert [name for name, _ in steps] == ["query", "boot.py", "image", "main.py", "check main.py", "check image",
                                           "check /rom", "reset"]
    for line in ("%s connect /dev/ttyUSB1 romfs query" % mp,
                 "%s connect /dev/ttyUSB1 romfs deploy %s" % (mp, image),
                 "%s connect /dev/ttyUSB1 fs cp %s :main.py" % (mp, romfs.BUILD / "slave-fs" / "main.py"),
                 "%s connect /dev/ttyUSB1 sha256sum :main.py" % mp,
                 "%s connect /dev/ttyUSB1 reset" % mp):
        assert line in out.splitlines()


def test_a_main_py_that_did_not_arrive_intact_is_an_error(fake_tools):
    calls, answer = fake_tools
    answer({"romfs query": "ROMFS0 partition has size 327680 bytes", "sha256sum": "0" * 64})
    with pytest.raises(DdrError) as e:
        deploy.deploy("slave", "/dev/ttyUSB1", say=lambda s: None)
    assert "does not match" in str(e.value)


def test_the_master_settings_file_is_checked_then_copied(tmp_path, fake_tools):
    from ddr.romfs import BUILD

    calls, answer = fake_tools
    good = tmp_path / "master.json"
    good.write_text('{"controller": "kanayama", "w_max_rad_s": 30.0}')
    deploy.deploy("master", "/dev/ttyUSB1", dry_run=True, say=lambda s: None)
    digest = hashlib.sha256((BUILD / "master-fs" / "main.py").read_bytes()).hexdigest()
    image = hashlib.sha256((BUILD / "master.romfs").read_bytes()).hexdigest()
    both = digest + "\n" + hashlib.sha256(good.read_bytes()).hexdigest()  # (one answer for both sha256sums)
    answer({"romfs query": "ROMFS0 partition has size 327680 bytes", "sha256sum": both, "hashlib": image,
            "listdir('/rom')": "['master']"})
    deploy.deploy("master", "/dev/ttyUSB1", say=lambda s: None, settings=str(good))
    assert [str(good), ":master.json"] in [c[-2:] for c in calls()]
    for text, words in (('{"loop_hz": 100}', "loop_hz"), ("[1, 2]", "JSON object"), ("{", "not JSON"),
                        ('{"bogus": 1}', "unknown master setting")):
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        with pytest.raises(DdrError) as e:
            deploy.deploy("master", "/dev/ttyUSB1", say=lambda s: None, settings=str(bad))
        assert words in str(e.value)
    with pytest.raises(DdrError):
        deploy.deploy("slave", "/dev/ttyUSB1", say=lambda s: None, settings=str(good))


def test_flash_takes_a_lower_baud_and_a_flash_mode(tmp_path, capsys, fake_tools):
    fw = firmware(tmp_path)
    assert main(["flash", "--port", "/dev/ttyUSB0", "--firmware", str(fw), "--baud", "115200", "--flash-mode", "dout",
                 "--dry-run"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.endswith("--baud 115200 write-flash --flash-size detect --flash-mode dout 0 %s" % fw)
    with pytest.raises(SystemExit) as e:  # argparse refuses it: usage and one line
        main(["flash", "--port", "/dev/ttyUSB0", "--firmware", str(fw), "--baud", "12"])
    assert e.value.code == 2


# A board running a MicroPython with its firmware frozen in (ddr firmware): the image check, the flash size it
# needs, and the deploy that copies main.py alone.

def test_a_frozen_master_build_is_taken_and_needs_2_mb(tmp_path, capsys, fake_tools):
    calls, answer = fake_tools
    fw = firmware(tmp_path, body=b"MicroPython ESP module with ESP8266 master/node.py")  # (no VfsRom: the 2 MiB build)
    assert deploy.check_firmware(fw) == (600 * 1024, "master")
    assert main(["flash", "--port", "/dev/ttyUSB0", "--firmware", str(fw), "--dry-run"]) == 0
    assert "with the master's firmware frozen in" in capsys.readouterr().out
    answer({"flash-id": "Detected flash size: 1MB"})
    with pytest.raises(DdrError) as e:
        deploy.flash("/dev/ttyUSB0", fw, say=lambda s: None)
    assert "1MB of flash" in str(e.value) and "at least 2 MB" in str(e.value) and len(calls()) == 1


def test_a_frozen_slave_build_fits_a_1_mb_board(tmp_path, fake_tools):
    calls, answer = fake_tools
    fw = firmware(tmp_path, body=b"MicroPython ESP module slave/node.py")
    answer({"flash-id": "Detected flash size: 1MB"})
    said = []
    deploy.flash("/dev/ttyUSB0", fw, say=said.append)
    assert [c[-1] for c in calls()] == ["flash-id", "erase-flash", str(fw)]
    assert "ddr deploy slave --frozen" in said[-1]


def test_a_frozen_deploy_checks_the_firmware_first_then_copies_main_py(capsys, fake_tools):
    from ddr.romfs import BUILD, source_digest

    calls, answer = fake_tools
    assert main(["deploy", "master", "--port", "/dev/ttyUSB1", "--frozen", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert " romfs " not in out and ":main.py" in out and "import master.node" in out and calls() == []
    digest = hashlib.sha256((BUILD / "master-fs" / "main.py").read_bytes()).hexdigest()
    answer({"sha256sum": digest, "_build": "frozen: " + source_digest("master")})
    deploy.deploy("master", "/dev/ttyUSB1", say=lambda s: None, frozen=True)
    steps = [c[3:5] for c in calls()]
    assert steps == [["exec", steps[0][1]], ["exec", steps[1][1]], ["fs", "cp"], ["sha256sum", ":main.py"], ["reset"]]
    assert "sys.path[:] = ['.frozen']" in steps[0][1]  # only the frozen code answers: not /rom, not the filesystem
    assert "master" in steps[1][1] and "boot.py" in steps[1][1]  # the filesystem's copies would shadow the frozen


@pytest.mark.parametrize("said, words", [
    ("frozen: none", "has not the master's firmware frozen in"),
    ("frozen: " + "0" * 64, "built from other sources"),
    ("frozen: unstamped", "no build stamp"),
    ("", "has not the master's firmware frozen in"),
])
def test_a_board_without_this_frozen_firmware_is_told_and_left_as_it_was(fake_tools, said, words):
    calls, answer = fake_tools
    answer({"_build": said} if said else {})
    with pytest.raises(DdrError) as e:
        deploy.deploy("master", "/dev/ttyUSB1", say=lambda s: None, frozen=True)
    assert words in str(e.value) and "\n" not in str(e.value)
    assert len(calls()) == 1  # the check alone: nothing removed or copied


def test_an_image_with_both_boards_frozen_in_is_refused(tmp_path):
    with pytest.raises(DdrError) as e:
        deploy.check_firmware(firmware(tmp_path, body=b"MicroPython ESP8266 master/node.py slave/node.py"))
    assert "both boards" in str(e.value)
