# `ddr provision`: the master's Wi-Fi network (wifi.json) and a fresh link key (host.key) onto its filesystem over
# USB with mpremote, checked by SHA-256, and the same key kept on the host, owner-only, for ddr.link.load_key.
#
# Order (nothing is lost on a failure): every argument is checked and the key is staged beside the host key file
# (a hidden 0600 temporary, fsynced) before the board is touched; the key file takes its name once the board has
# read both files back intact, and the staged copy is removed on any failure before that (a failed reset after it
# keeps the key: the board has it). An existing key file (another robot's, perhaps) is replaced only with
# force=True. The key and the password never appear in a command line or in output: mpremote copies them from 0600
# files in a private temporary folder, removed after.
import getpass
import hashlib
import json
import os
import secrets
import shutil
import sys
import tempfile

from ddr import deploy
from ddr.errors import DdrError

KEY_BYTES = 32  # common/auth.KEY_LEN: HMAC-SHA256's block-sized key
_HEX = set("0123456789abcdefABCDEF")
_PLACEHOLDER = "<private temporary folder>"
_FILES = ("wifi.json", "host.key")  # board.py's _WIFI and _KEY, at the filesystem root beside main.py


def check_ssid(ssid):
    """An SSID as the ESP8266 takes it: 1 to 32 bytes of UTF-8, no NUL (the SDK's strings are C strings)."""
    try:
        n = len(ssid.encode("utf-8"))
    except UnicodeEncodeError:
        raise DdrError("the SSID %r is not valid UTF-8" % ssid) from None
    if not 1 <= n <= 32 or "\0" in ssid:
        raise DdrError("the SSID must be 1 to 32 bytes of UTF-8 without NUL (%r is %d bytes)" % (ssid, n))
    return ssid


def check_password(password):
    """A WPA2 passphrase (8 to 63 printable ASCII characters) or a raw PSK (64 hex digits); never echoed."""
    if len(password) == 64 and set(password) <= _HEX:
        return password
    printable = all(" " <= c <= "~" for c in password)
    if not 8 <= len(password) <= 63 or not printable:
        raise DdrError("the Wi-Fi password must be 8 to 63 printable ASCII characters or 64 hex digits (this one has "
                       "%d characters%s)" % (len(password), "" if printable else ", not all printable ASCII"))
    return password


def read_password(password_file=None, open_network=False, ssid="", stdin=None, ask=getpass.getpass):
    """The password: the first line of password_file, "" for an open network, else asked twice without echo when
    stdin is a terminal. Never a command-line argument: it would show in `ps`."""
    stdin = stdin or sys.stdin
    if open_network:
        return ""
    if password_file is not None:
        try:
            with open(password_file, "rb") as f:
                first = f.read().split(b"\n", 1)[0].rstrip(b"\r")
        except OSError as exc:
            raise DdrError("cannot read the password file %s: %s" % (password_file, exc.strerror)) from None
        try:
            text = first.decode("ascii")
        except UnicodeDecodeError:
            raise DdrError("the first line of %s is not ASCII: a WPA2 password is 8 to 63 printable ASCII characters "
                           "or 64 hex digits" % password_file) from None
        if not text:
            raise DdrError("the first line of %s is empty (for an open network, use --open instead)" % password_file)
        return check_password(text)
    if not stdin.isatty():
        raise DdrError("no Wi-Fi password: give --password-file FILE, run at a terminal to be asked, or --open for an "
                       "open network")
    password = check_password(ask("Wi-Fi password for %s: " % ssid))
    if ask("again: ") != password:
        raise DdrError("the two passwords differ: nothing was written")
    return password


def key_path(key_file=None):
    """Where the host tools look for the key: key_file, else $DDR_KEY_FILE, else ~/.config/ddr/robot.key."""
    from ddr.link import DEFAULT_KEY_FILE, KEY_ENV

    return os.path.abspath(os.path.expanduser(key_file or os.environ.get(KEY_ENV) or DEFAULT_KEY_FILE))


def _refuse_existing(path):
    if os.path.lexists(path):
        raise DdrError("%s already holds a link key (another robot's?): give --key-file NEW for this robot, or --force "
                       "to replace it" % path)


def check(ssid, key_file=None, force=False):
    """What can be refused before the password is asked for: the SSID and the key file. Returns the key's path."""
    check_ssid(ssid)
    path = key_path(key_file)
    if os.path.isdir(path):
        raise DdrError("the key file %s is a folder: give a file's path" % path)
    if not force:
        _refuse_existing(path)
    return path


def commands(port, folder=_PLACEHOLDER):
    """The mpremote command lines, as (step, argv): both files copied to the board's root, read back, the reset."""
    steps = [("copy " + name, deploy._mpremote(port, "fs", "cp", os.path.join(folder, name), ":" + name))
             for name in _FILES]
    steps += [("check " + name, deploy._mpremote(port, "sha256sum", ":" + name)) for name in _FILES]
    return steps + [("reset", deploy._mpremote(port, "soft-reset"))]


def _private_file(path, data):
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _stage_key(path, data):
    """data in a hidden 0600 file beside path (its folder made 0700 if new), fsynced; returns the staged path."""
    folder = os.path.dirname(path)
    staged = None
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        fd, staged = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")  # 0600
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        if staged is not None:
            os.unlink(staged)
        raise DdrError("cannot write the key file in %s: %s (nothing was written to the board)" % (
            folder, exc.strerror)) from None
    return staged


def _missing_folders(folder):
    """The folders makedirs(folder) would create, deepest first (removed again if the key is not kept)."""
    missing = []
    while folder and not os.path.isdir(folder):
        missing.append(folder)
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    return missing


def _remove_folders(folders):
    for f in folders:  # deepest first; only while empty (nothing of anyone else's is touched)
        try:
            os.rmdir(f)
        except OSError:
            break


def provision(port, ssid, password, key_file=None, force=False, dry_run=False, say=print):
    """Wi-Fi settings and a fresh key onto the master at port; the key into key_file. Returns the key file's path."""
    path = check(ssid, key_file, force)
    if password:
        check_password(password)
    replacing = os.path.lexists(path)
    if dry_run:
        say("# wifi.json: network %r, %s; host.key: a fresh 32-byte key, also written to %s%s" % (
            ssid, "password of %d characters (not shown)" % len(password) if password else "open (no password)",
            path, " (replacing it)" if replacing else ""))
        say("# the files are written to %s (owner-only) and removed after; the board must be at its REPL "
            "(GPIO16 jumper fitted at reset)" % _PLACEHOLDER)
        steps = commands(port)
        for _, c in steps:
            say(" ".join(deploy._quote(a) for a in c))
        return path
    key = secrets.token_bytes(KEY_BYTES)
    files = {"wifi.json": json.dumps({"ssid": ssid, "password": password}, ensure_ascii=False).encode(),
             "host.key": (key.hex() + "\n").encode()}
    made = _missing_folders(os.path.dirname(path))  # (~/.config/ddr on a first provision)
    try:
        staged = _stage_key(path, files["host.key"])
    except DdrError:
        _remove_folders(made)
        raise
    folder = tempfile.mkdtemp(prefix="ddr-provision-")  # 0700
    try:
        try:
            for name, data in files.items():
                _private_file(os.path.join(folder, name), data)
        except OSError as exc:
            raise DdrError("cannot write the temporary files in %s: %s" % (folder, exc.strerror)) from None
        steps = commands(port, folder)
        for step, cmd in steps[:-1]:
            name = step.split()[-1]
            if step.startswith("copy"):
                say("writing %s" % name)
                deploy._run(cmd, "writing %s to the board (is it at its REPL? fit the GPIO16 jumper and reset, "
                            "docs/pins.md)" % name, timeout=60)
            elif hashlib.sha256(files[name]).hexdigest() not in deploy._run(cmd, "reading %s back" % name,
                                                                             timeout=60):
                raise DdrError("%s on the board does not match what was written: provision again" % name)
        if os.path.lexists(path) and not force:  # (appeared meanwhile)
            _refuse_existing(path)
        os.replace(staged, path)  # the board holds the key now: from here on the host keeps it
        staged = None
        dfd = os.open(os.path.dirname(path), os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        if staged is not None:  # the key was not kept: nor the folders made for it
            os.unlink(staged)
            _remove_folders(made)
    stored = "the key is in %s (%s, owner-only, read by ddr.link.load_key)" % (path, "replaced" if replacing else "new")
    say("resetting the board")
    try:
        deploy._run(steps[-1][1], "resetting the board", timeout=30)
    except DdrError as exc:
        raise DdrError("%s; both files are on the board and checked, and %s: reset it by hand" % (
            exc, stored)) from None
    say("done: the master has wifi.json (network %r) and a fresh link key; %s. Remove the GPIO16 jumper "
        "and reset: the master joins the network" % (ssid, stored))
    return path
