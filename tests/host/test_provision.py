# ddr provision without a board: the dry run's command lines, and real runs against an mpremote stand-in that keeps
# the board's filesystem in a folder (fs cp, sha256sum, soft-reset), can fail a chosen step, and records the mode of
# every file it was given to copy.
import json
import os
import re
import stat
import sys

import pytest

from ddr import deploy, link, provision
from ddr.cli import main
from ddr.errors import DdrError

PASSWORD = "correct horse battery"


@pytest.fixture
def board(tmp_path, monkeypatch):
    """An mpremote stand-in: calls.json logs each argv (and the mode of each cp source), fs/ is the board's root,
    a "fail" entry in control.json makes the call whose arguments contain it exit 1 as mpremote does."""
    fs = tmp_path / "fs"
    fs.mkdir()
    log = tmp_path / "calls.json"
    log.write_text("[]")
    control = tmp_path / "control.json"
    control.write_text("{}")
    script = tmp_path / "fake_mpremote.py"
    script.write_text(
        "import hashlib, json, os, shutil, sys\n"
        "log, control, fs = sys.argv[1:4]\n"
        "argv = sys.argv[4:]\n"
        "entry = {'argv': argv}\n"
        "if argv[2:4] == ['fs', 'cp']:\n"
        "    entry['mode'] = oct(os.stat(argv[4]).st_mode & 0o777)\n"
        "calls = json.load(open(log)); calls.append(entry); json.dump(calls, open(log, 'w'))\n"
        "fail = json.load(open(control)).get('fail')\n"
        "if fail and fail in ' '.join(argv):\n"
        "    print('mpremote: could not enter raw repl', file=sys.stderr)\n"
        "    sys.exit(1)\n"
        "if argv[2:4] == ['fs', 'cp']:\n"
        "    shutil.copyfile(argv[4], os.path.join(fs, argv[5].lstrip(':')))\n"
        "elif argv[2] == 'sha256sum':\n"
        "    print(hashlib.sha256(open(os.path.join(fs, argv[3].lstrip(':')), 'rb').read()).hexdigest())\n")
    w = tmp_path / "mpremote"
    w.write_text("#!/bin/sh\nexec %s %s %s %s %s \"$@\"\n" % (sys.executable, script, log, control, fs))
    w.chmod(0o755)
    monkeypatch.setattr(deploy, "tool", lambda name: str(w))
    monkeypatch.delenv(link.KEY_ENV, raising=False)
    monkeypatch.setattr(link, "DEFAULT_KEY_FILE", str(tmp_path / "home" / ".config" / "ddr" / "robot.key"))

    class Board:
        root = fs
        tool = str(w)
        default_key = tmp_path / "home" / ".config" / "ddr" / "robot.key"

        @staticmethod
        def calls():
            return json.loads(log.read_text())

        @staticmethod
        def fail(words):
            control.write_text(json.dumps({"fail": words}))

    return Board


def password_file(tmp_path, text=PASSWORD + "\nsecond line ignored\n"):
    p = tmp_path / "wifi.txt"
    p.write_text(text)
    return str(p)


def test_the_dry_run_prints_exactly_the_command_lines_and_runs_nothing(tmp_path, capsys, board):
    assert main(["provision", "--port", "/dev/ttyUSB0", "--ssid", "workshop", "--password-file",
                 password_file(tmp_path), "--dry-run"]) == 0
    out = capsys.readouterr().out.splitlines()
    mp = board.tool
    assert out[0] == ("# wifi.json: network 'workshop', password of 21 characters (not shown); host.key: a fresh "
                      "32-byte key, also written to %s" % board.default_key)
    assert out[2:] == ["%s connect /dev/ttyUSB0 fs cp '<private temporary folder>/wifi.json' :wifi.json" % mp,
                       "%s connect /dev/ttyUSB0 fs cp '<private temporary folder>/host.key' :host.key" % mp,
                       "%s connect /dev/ttyUSB0 sha256sum :wifi.json" % mp,
                       "%s connect /dev/ttyUSB0 sha256sum :host.key" % mp,
                       "%s connect /dev/ttyUSB0 soft-reset" % mp]
    assert board.calls() == [] and not board.default_key.parent.exists()
    assert PASSWORD not in "\n".join(out)


def test_provision_writes_both_files_to_the_board_and_the_key_owner_only(tmp_path, capsys, board, monkeypatch):
    assert main(["provision", "--port", "/dev/ttyUSB0", "--ssid", "workshop", "--password-file",
                 password_file(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert json.loads((board.root / "wifi.json").read_text()) == {"ssid": "workshop", "password": PASSWORD}
    on_board = (board.root / "host.key").read_text()
    assert re.fullmatch("[0-9a-f]{64}\n", on_board)
    key_file = board.default_key
    assert key_file.read_text() == on_board
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert stat.S_IMODE(key_file.parent.stat().st_mode) == 0o700
    assert os.listdir(key_file.parent) == ["robot.key"]  # the staged copy took its name
    assert link.load_key() == bytes.fromhex(on_board)
    assert link.load_key(str(key_file)) == bytes.fromhex(on_board)
    monkeypatch.setenv(link.KEY_ENV, str(key_file))
    assert link.load_key() == bytes.fromhex(on_board)
    calls = board.calls()
    assert [c["argv"][2:4] for c in calls] == [["fs", "cp"], ["fs", "cp"], ["sha256sum", ":wifi.json"],
                                              ["sha256sum", ":host.key"], ["soft-reset"]]
    assert [c["argv"][-1] for c in calls[:2]] == [":wifi.json", ":host.key"]
    assert [c["mode"] for c in calls[:2]] == ["0o600", "0o600"]  # the temporary files, owner-only...
    assert not any(os.path.exists(c["argv"][4]) for c in calls[:2])  # ...and removed after
    key = on_board.strip()
    everything = captured.out + captured.err + json.dumps(calls)
    assert key not in everything and key.upper() not in everything and PASSWORD not in everything
    assert str(key_file) in captured.out and "jumper" in captured.out


def test_an_open_network_and_a_raw_psk(tmp_path, board):
    provision.provision("/dev/ttyUSB0", "café ☕", "", say=lambda s: None)
    assert json.loads((board.root / "wifi.json").read_text("utf-8")) == {"ssid": "café ☕", "password": ""}
    psk = "0123456789abcdefABCDEF" * 2 + "01234567890123456789"
    assert provision.read_password(password_file(tmp_path, psk)) == psk
    assert main(["provision", "--port", "p", "--ssid", "x", "--open", "--key-file", str(tmp_path / "k")]) == 0


@pytest.mark.parametrize("ssid, text, words", [
    ("", PASSWORD, "1 to 32 bytes"),
    ("x" * 33, PASSWORD, "1 to 32 bytes"),
    ("é" * 17, PASSWORD, "(%r is 34 bytes)" % ("é" * 17)),
    ("a\0b", PASSWORD, "without NUL"),
    ("workshop", "short77", "8 to 63 printable ASCII"),
    ("workshop", "x" * 64, "8 to 63 printable ASCII"),  # 64 characters, not hex
    ("workshop", "tab\tinside", "not all printable ASCII"),
    ("workshop", "", "empty (for an open network, use --open"),
    ("workshop", "pässwörd", "not ASCII"),
])
def test_a_bad_ssid_or_password_is_refused_before_any_command(tmp_path, capsys, board, ssid, text, words):
    assert main(["provision", "--port", "/dev/ttyUSB0", "--ssid", ssid, "--password-file",
                 password_file(tmp_path, text)]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and (not text or text not in err)
    assert board.calls() == [] and not board.default_key.parent.exists()


def test_the_password_is_asked_twice_at_a_terminal_and_never_taken_otherwise():
    class Tty:
        def __init__(self, tty):
            self.tty = tty

        def isatty(self):
            return self.tty

    answers = iter([PASSWORD, PASSWORD])
    assert provision.read_password(ssid="w", stdin=Tty(True), ask=lambda prompt: next(answers)) == PASSWORD
    answers = iter([PASSWORD, PASSWORD + "!"])
    with pytest.raises(DdrError, match="differ"):
        provision.read_password(ssid="w", stdin=Tty(True), ask=lambda prompt: next(answers))
    with pytest.raises(DdrError, match="--password-file FILE"):
        provision.read_password(ssid="w", stdin=Tty(False), ask=lambda prompt: pytest.fail("asked"))


def test_an_existing_key_file_is_refused_without_force(tmp_path, capsys, board):
    old = tmp_path / "robot_a.key"
    old.write_text("ab" * 32 + "\n")
    args = ["provision", "--port", "/dev/ttyUSB0", "--ssid", "workshop", "--password-file", password_file(tmp_path),
            "--key-file", str(old)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(old) in err and "--force" in err and "--key-file" in err
    assert board.calls() == [] and old.read_text() == "ab" * 32 + "\n"
    assert main(args + ["--force"]) == 0
    assert "%s (replaced" % old in capsys.readouterr().out
    assert old.read_text() == (board.root / "host.key").read_text() != "ab" * 32 + "\n"
    assert stat.S_IMODE(old.stat().st_mode) == 0o600


@pytest.mark.parametrize("fail", [":wifi.json", ":host.key", "sha256sum :wifi.json", "sha256sum :host.key"])
def test_a_failed_board_write_leaves_no_key_on_the_host(tmp_path, board, fail):
    board.fail(fail)
    with pytest.raises(DdrError) as e:
        provision.provision("/dev/ttyUSB0", "workshop", PASSWORD, say=lambda s: None)
    assert "could not enter raw repl" in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "home").exists()  # neither the key file nor its staged copy, nor ~/.config/ddr made for it
    # with --force, the key being replaced stays as it was
    old = tmp_path / "robot_a.key"
    old.write_text("ab" * 32 + "\n")
    with pytest.raises(DdrError):
        provision.provision("/dev/ttyUSB0", "workshop", PASSWORD, key_file=str(old), force=True, say=lambda s: None)
    assert old.read_text() == "ab" * 32 + "\n" and sorted(os.listdir(tmp_path)).count("robot_a.key") == 1
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".robot_a.key")]


def test_a_failed_reset_after_the_checks_keeps_the_key_and_says_so(board):
    board.fail("soft-reset")
    with pytest.raises(DdrError) as e:
        provision.provision("/dev/ttyUSB0", "workshop", PASSWORD, say=lambda s: None)
    assert "the key is in %s" % board.default_key in str(e.value) and "reset it by hand" in str(e.value)
    assert board.default_key.read_text() == (board.root / "host.key").read_text()


def test_a_file_that_did_not_arrive_intact_is_an_error(tmp_path, board, monkeypatch):
    real = deploy._run

    def corrupting(cmd, what, timeout=600):
        out = real(cmd, what, timeout)
        if cmd[-3:-2] == ["cp"] and cmd[-1] == ":host.key":
            (board.root / "host.key").write_text("0" * 64 + "\n")
        return out

    monkeypatch.setattr(deploy, "_run", corrupting)
    with pytest.raises(DdrError, match="host.key on the board does not match"):
        provision.provision("/dev/ttyUSB0", "workshop", PASSWORD, say=lambda s: None)
    assert not board.default_key.exists()
