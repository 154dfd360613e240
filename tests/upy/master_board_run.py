# Run under the MicroPython unix port, sim/upy_board first on MICROPYPATH, in an empty directory (or one holding the
# master.json under test): the master's own boot and main loop (firmware/master/main.py -> board.run()) on the fake
# machine, os and time of sim/upy_board.
# Usage: master_board_run.py escape|settings|faults MAIN_PY
#   escape    GPIO16 jumper fitted: main.py returns at once and the REPL keeps UART0 at 80 MHz.
#   settings  no jumper: UART0 is taken from the REPL, 160 MHz, UART0 opened for the slave link, the node built
#             with master.json (if any); prints the gaps between the HEARTBEATs it sends (its loop rate shows there).
#   faults    a KeyboardInterrupt out of a UART read (a Ctrl-C still pending from before main.py turned it off):
#             board.run() sends nothing for a second, builds the node again and goes on, never leaving main.py.
#   wifi      wifi.json, host.key and master.json (host_port) in the directory: the station joins, the access point
#             goes off, and a host connecting to 127.0.0.1:host_port (the unix port's real socket) gets HELLO with
#             has_key 1, then the POSE stream it asks for.
import sys

import world
from common import frame
from common import messages as M

MODE = sys.argv[1]
MAIN_PY = sys.argv[2]
BOOT_LOG = ["Pin(16).value() -> 1", "dupterm(None, 1)", "freq(160000000)",
            "UART(0, 115200, rxbuf=256, timeout=0, timeout_char=1)"]


def boot_main():
    """main.py as the board runs it: a script, in fresh globals."""
    with open(MAIN_PY) as f:
        src = f.read()
    # (exec of the source, not of compile()'s code: the ESP8266 build has no compile(), and these runs go on the 32-bit
    # build configured like it too)
    exec(src, {"__name__": "__main__"})


def heartbeats():
    """The uptimes (ms) of the HEARTBEATs the master wrote, and the ids of everything it wrote."""
    got = []

    def on_frame(msg_id, seq, flags, body, n):
        got.append((msg_id, M.unpack(msg_id, body)))

    p = frame.Parser(on_frame, M.SCHEMAS, M.SIZES)
    p.feed(world.line.take_tx())
    assert p.rejected() == 0, p.rejected()
    return [v[0] for i, v in got if i == M.HEARTBEAT], [i for i, v in got]


def run(cut_us, faults=None, events=()):
    world.power_up(cut_at_us=cut_us, read_cost_us=50)  # nobody steps the passes: each clock read is 50 us
    if faults:
        world.faults.update(faults)
    world.at.extend(events)
    try:
        boot_main()
    except SystemExit:  # the power cut
        return
    raise AssertionError("main.py returned without the jumper: %r" % world.log)


def escape():
    world.power_up(jumper=True)
    boot_main()  # returns: the board is at the REPL
    assert world.log == ["Pin(16).value() -> 0"], world.log
    assert world.dupterm_slots[1] == "REPL" and world.cpu_hz == 80000000
    assert world.line.tx_n == 0  # nothing sent to the slave
    print("master_board_run escape: ok; the jumper leaves the REPL on UART0")


def dropped():
    """The settings' modules are gone once the node is built (board.unload_settings): their heap is the loop's."""
    import master

    for name in ("config", "store"):
        assert "master." + name not in sys.modules and not hasattr(master, name), name


def gaps(times):
    return ",".join("%d" % (times[i] - times[i - 1]) for i in range(1, len(times)))


def settings():
    run(2100000)
    assert world.log == BOOT_LOG, world.log
    beats, ids = heartbeats()
    assert set(ids) == {M.HEARTBEAT}, ids  # the slave is never heard: BOOT sends heartbeats only
    dropped()
    print("master_board_run settings: ok; heartbeats=%d gaps_ms=%s" % (len(beats), gaps(beats)))


def faults():
    run(3100000, {"UART.readinto": [1000000, KeyboardInterrupt]})
    log = world.log
    assert log[:4] == BOOT_LOG, log
    assert log[4:] == ["raise KeyboardInterrupt in UART.readinto", "sleep 1000 ms, motors off"], log
    beats, ids = heartbeats()
    restart = [i for i in range(1, len(beats)) if beats[i] < beats[i - 1]]  # the new node's uptime starts again
    assert len(restart) == 1, beats
    k = restart[0]
    dropped()  # (the rebuilt node imported them again)
    print("master_board_run faults: ok; heartbeats=%d before=%d after=%d gaps_ms=%s"
          % (len(beats), k, len(beats) - k, gaps(beats)))


def wifi():
    import json
    import socket

    from common import host_messages as H

    with open("master.json") as f:
        port = json.load(f)["host_port"]
    got = []
    client = []

    def on_frame(msg_id, seq, flags, body, n):
        got.append(msg_id)

    p = frame.Parser(on_frame, M.SCHEMAS, M.SIZES)

    def connect():
        s = socket.socket()
        s.connect(socket.getaddrinfo("127.0.0.1", port)[0][-1])  # the listener's backlog takes it at once
        s.setblocking(False)
        client.append(s)

    def read():
        data = client[0].read(4096)
        if data:
            p.feed(bytearray(data))

    def ask_stream():
        read()
        out = bytearray(frame.MAX_WIRE)
        client[0].write(out[:frame.encode(H.STREAM, 0, bytes((10,)), 1, M.SCHEMAS[H.STREAM], out, 0, 0)])

    run(2100000, events=[(500000, connect), (1000000, ask_stream), (2000000, read)])
    log = world.log
    assert log == BOOT_LOG + ["WLAN(AP).active(False)", "WLAN(STA).active(True)",
                              "WLAN(STA).connect('workshop', <9-char password>)"], log
    assert got[0] == H.HELLO and p.rejected() == 0, (got, p.rejected())
    assert got.count(H.POSE) >= 8, got  # 10 Hz for about a second
    print("master_board_run wifi: ok; frames=%d pose=%d" % (len(got), got.count(H.POSE)))


{"escape": escape, "settings": settings, "faults": faults, "wifi": wifi}[MODE]()
