# `ddr sim serve`: the simulated slave (a pty, and a TCP port if asked) or the whole robot (its master's host link
# on a TCP port) in real time, for any program that takes a pyserial URL. Prints its endpoints on the first line.
import os
import secrets
import signal
import tempfile
import time

from ddr import outputs
from ddr.errors import DdrError

ROBOT_PORT = 2323  # as on the board (master.json's host_port)


def _check(args):
    if args.tcp is not None and args.tcp > 65535:
        raise DdrError("--tcp %d: a TCP port is 0 to 65535" % args.tcp)
    if args.speed > 100:
        raise DdrError("--speed %g: at most 100 (the simulator runs the robot about 20x real time)" % args.speed)
    _check_settings(args.store)
    oled = getattr(args, "oled", None)
    if oled:
        if not args.robot:
            raise DdrError("--oled is the robot's display (ddr sim serve --robot --oled PAGE.png)")
        if not oled.lower().endswith(".png"):
            raise DdrError("--oled %s: the page is written as a PNG (a .png file)" % oled)
    outputs.check(files=[("--store", args.store), ("--oled", oled)])  # (folders that exist and take files)


def _check_settings(path):
    """--store: a new file, or the slave's own settings file (slave/store.py's versioned, checksummed JSON); never
    a folder (nothing would be saved) nor another file (it would be overwritten)."""
    if path is None:
        return
    if os.path.isdir(path):
        raise DdrError("--store %s: a folder; give the settings file's name (e.g. %s)"
                       % (path, os.path.join(path, "slave.json")))
    if os.path.exists(path):
        from slave.store import Store

        if not Store(os, path).load()[1]:
            raise DdrError("--store %s: not a slave settings file (it would be overwritten); give a new file's name "
                           "or one ddr sim serve wrote" % path)


def robot_key(path):
    """The robot's link key: from the file given, else a fresh one written (owner-only) to a new temporary
    folder. Returns (key, path, folder): folder is the TemporaryDirectory to clean up on exit, or None."""
    from ddr.link import LinkError, load_key

    if path:
        try:
            return load_key(path), path, None
        except LinkError as exc:
            raise DdrError(str(exc)) from None
    key = secrets.token_bytes(32)
    folder = tempfile.TemporaryDirectory(prefix="ddr-sim-")
    path = os.path.join(folder.name, "robot.key")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key, path, folder


def _sigterm_as_ctrl_c():
    """SIGTERM from here on is Ctrl-C: what this process made (the temporary key's folder) is removed either way.
    Set before anything is made or printed (a SIGTERM right after the first line used to skip the clean-up)."""
    signal.signal(signal.SIGTERM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))


def _wait(alive, error, what):
    """Until Ctrl-C (or SIGTERM), or the simulation stops by itself."""
    try:
        while alive():
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    if error():
        raise DdrError("the simulated %s stopped: %s" % (what, error()))
    return 0


def serve_slave(args):
    from sim.endpoint import PtyEndpoint
    from sim.slave_sim import SlaveSim

    _check(args)
    _sigterm_as_ctrl_c()
    try:
        ep = PtyEndpoint(SlaveSim(link=True, seed=args.seed, store_path=args.store), realtime=True,
                         speed=args.speed, tcp_port=args.tcp)
    except OSError as exc:
        raise DdrError("--tcp %s: %s" % (args.tcp, exc.strerror or exc)) from None
    pty = ep.start()
    tcp = " and %s (one UART: both hear the slave)" % ep.tcp.url if ep.tcp is not None else ""
    print("simulated slave on %s%s (115200 baud, real time x%g); Ctrl-C stops it" % (pty, tcp, args.speed),
          flush=True)
    try:
        return _wait(lambda: ep._thread is not None and ep._thread.is_alive(), lambda: ep.error, "slave")
    finally:
        ep.close()


def serve_robot(args):
    from sim.endpoint import OledPng, RobotServer, UartTap
    from sim.net import TcpListener
    from sim.robot_sim import RobotSim

    _check(args)
    _sigterm_as_ctrl_c()
    key, key_path, key_folder = robot_key(args.key_file)
    port = ROBOT_PORT if args.tcp is None else args.tcp
    try:
        listener = TcpListener(port)
    except OSError as exc:
        if key_folder is not None:
            key_folder.cleanup()
        raise DdrError("--tcp %d: %s (--tcp 0 picks any free port)" % (port, exc.strerror or exc)) from None
    robot = RobotSim(seed=args.seed, store_path=args.store, listener=listener, key=key, oled=bool(args.oled))
    # one pty per direction: each carries one sender's frames (its modes, its sequence numbers) for ddr monitor
    taps = (UartTap(robot.slave.down), UartTap(robot.slave.up)) if args.pty else ()
    png = OledPng(args.oled, robot.master.i2c) if args.oled else None

    def on_step(r):
        if png is not None:
            png.update()
        for tap in taps:
            tap.drain()

    server = RobotServer(robot, speed=args.speed, on_step=on_step)
    server.start()
    extra = ("  slave UART taps: to-slave %s from-slave %s (read-only; ddr monitor --from master / --from slave)"
             % (taps[0].path, taps[1].path) if taps else "")
    if png is not None:
        extra += "  OLED %s" % args.oled
    temporary = " (temporary: removed when this stops)" if key_folder is not None else ""
    print("simulated robot: master socket://127.0.0.1:%d  key %s%s%s  (real time x%g); Ctrl-C stops it"
          % (listener.port, key_path, temporary, extra, args.speed), flush=True)
    try:
        return _wait(server.alive, lambda: server.error, "robot")
    finally:
        server.close()
        listener.close()
        robot.slave.close()
        if key_folder is not None:
            key_folder.cleanup()
        for tap in taps:
            tap.close()
