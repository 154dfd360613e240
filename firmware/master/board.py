# The master board: the boot order, the REPL escape, and `machine`'s UART and clock injected into the logic.
#
# Boot (docs/pins.md, "Master"): main.py turns Ctrl-C off, run() reads the GPIO16 jumper once and, unless it is
# fitted, takes UART0 from the REPL, sets 160 MHz and opens UART0 for the slave link. Only the jumper leads to the
# REPL; nothing the slave sends can (its telemetry carries 0x03 bytes, Ctrl-C). The master drives no motor: what
# keeps the robot still through a master reset is the slave's command watchdog (no SET_SPEED for 300 ms: ramp to
# zero; no frame for 500 ms: motors off).
# This module's top level has no branch, and must keep none: a Ctrl-C that arrived just before main.py turned it off
# is raised at the first branch the VM takes, and that must lie inside run()'s try.
import gc
import os
import sys
import time

import machine
import micropython

from micropython import const

from master.pins import MAINTENANCE, OLED_SCL, OLED_SDA

_UART_BAUD = const(115200)
_UART_RXBUF = const(256)  # bytes of UART0 ring buffer: 22 ms of the line (the port's default of 16 holds 1.3 ms)
_CPU_HZ = const(160000000)  # the port runs at 80 MHz until told (80 or 160 only)
_I2C_HZ = const(400000)  # SoftI2C (the ESP8266 has no I2C hardware): a page of the OLED takes about 3 ms
# an SSD1306 never stretches the clock: a line held low (a module whose supply came loose clamps it) is a fault, given
# up on after 1 ms rather than SoftI2C's default 50 ms (extmod/machine_i2c.c), in the main loop's pass
_I2C_TIMEOUT_US = const(1000)
_RETRY_MS = const(1000)  # after a failure, with nothing sent meanwhile, the node is built again
_SETTINGS = "master.json"  # on the board's filesystem, beside main.py
_WIFI = "wifi.json"  # {"ssid": ..., "password": ...}: the network the host link joins (none: no Wi-Fi)
_KEY = "host.key"  # the link key, 64 hex digits (none: the host link is read-only)
_IPPROTO_TCP = const(6)  # (lwIP's IP_PROTO_TCP, as Linux's)
_GC_FREE = const(6144)  # bytes of free heap below which the host link's garbage is collected
# the OLED page (about 3 KB with its module and the driver's page buffer, docs/oled.md) only if this much is free once
# the node and the host link are built: a 100-vertex path takes about 2.7 KB more, and the host link's garbage needs
# room
_OLED_MIN_FREE = const(9216)


def maintenance_requested():
    """The REPL escape: the GPIO16 jumper to GND, read once at power-up, with no window and no delay. GPIO16 has
    neither a pull nor an IRQ of its own: the board carries a 10 k pull-up."""
    return machine.Pin(MAINTENANCE, machine.Pin.IN).value() == 0


def take_uart():
    """UART0 from the REPL (dupterm slot 1) for the slave link, and the CPU at 160 MHz."""
    os.dupterm(None, 1)
    machine.freq(_CPU_HZ)
    return machine.UART(0, _UART_BAUD, rxbuf=_UART_RXBUF, timeout=0)  # timeout 0: readinto returns None at once


def oled():
    """The OLED status page (master/oled.py, docs/oled.md) on an SSD1306 at 0x3C, SDA GPIO4 / SCL GPIO5, through
    the firmware's frozen `ssd1306` driver; None when no display answers (OSError) or the firmware lacks the driver
    (a build other than FLASH_2M_ROMFS): the robot runs without a display."""
    from master import oled as page

    try:
        import ssd1306
    except ImportError:
        return None
    i2c = machine.SoftI2C(scl=machine.Pin(OLED_SCL), sda=machine.Pin(OLED_SDA), freq=_I2C_HZ, timeout=_I2C_TIMEOUT_US)
    return page.build(ssd1306.SSD1306_I2C, i2c)


def wifi():
    """The host link's network (docs/host-link.md): station mode on wifi.json's network (joined in the background;
    the access point a fresh board starts is turned off), a non-blocking TCP server on master.json's host_port,
    and the link key of host.key (both files written over USB by `ddr provision`). Returns (listener, key pads or None: read-only), or
    None without wifi.json: the radio stays off and the robot is driven over nothing but its own goals."""
    import json

    try:
        with open(_WIFI) as f:
            w = json.load(f)
        ssid = w["ssid"]
        password = w.get("password", "")
    except (OSError, ValueError, KeyError, TypeError):
        return None
    import binascii

    import network
    import socket

    from common import auth
    from master import config, store

    try:
        port = config.merged(store.load(_SETTINGS))["host_port"]
    except Exception:  # (start() falls back to the defaults too)
        port = config.defaults()["host_port"]
    network.WLAN(network.AP_IF).active(False)
    sta = network.WLAN(network.STA_IF)
    sta.active(True)
    if not sta.isconnected():
        sta.connect(ssid, password)  # returns at once; the SDK keeps trying
    pad = None
    try:
        with open(_KEY) as f:
            key = binascii.unhexlify(f.read().strip())
        if len(key) == auth.KEY_LEN:
            pad = auth.pads(key)
    except (OSError, ValueError):
        pass
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(socket.getaddrinfo("0.0.0.0", port)[0][-1])
    s.listen(2)
    s.setblocking(False)
    return _Listener(s), pad


class _Listener:
    """The listening socket as the host link asks it: ready() (select.poll's ipoll reuses its tuple: no heap, where
    an accept() with nobody waiting would raise, and an exception takes heap), accept(): each connection with
    TCP_NODELAY, so that every frame leaves at once (with Nagle's algorithm a frame waits in lwIP until the host
    has acknowledged the one before it, up to its delayed-ACK time: ACKs and the POSE stream would come late and in
    bursts)."""

    def __init__(self, sock):
        import select
        import socket

        self.sock = sock
        self._poll = select.poll()
        self._poll.register(sock, select.POLLIN)
        # (lwIP's TF_NODELAY; the unix port's socket module, which the board tests run on, has no such constant:
        # Linux's is 1)
        self._nodelay = getattr(socket, "TCP_NODELAY", 1)

    def ready(self):
        for _ in self._poll.ipoll(0):
            return True
        return False

    def accept(self):
        got = self.sock.accept()
        try:
            got[0].setsockopt(_IPPROTO_TCP, self._nodelay, 1)
        except OSError:  # (a stack without the option: the link works, its frames may come in bursts)
            pass
        return got


def _collect():
    """After an authenticated frame (its HMAC leaves a few hundred bytes of garbage): a collection, in a pass with
    time to spare, once the free heap runs low, so that none falls at an allocation in the position loop."""
    if gc.mem_free() < _GC_FREE:
        gc.collect()


def unload_settings():
    """The settings' modules serve the boot only: the node keeps the dict config.merged made, and nothing reads
    them after. Dropped from sys.modules and from their package once the node is built, their functions and tables
    (0.9 KB by the 1.55 rule, 0.7 KB on the 32-bit build, docs/memory.md) go back to the heap; a node built again
    imports them again."""
    import master

    names = master.__dict__  # the package's globals, which hold each submodule imported from it
    for name in ("config", "store"):
        sys.modules.pop("master." + name, None)
        names.pop(name, None)


def start(uart, net):
    """The node on this board's UART and clock, with the settings of master.json, and the host link on `net`
    (wifi()'s). Its modules are imported here, after the REPL has let go of UART0: importing them is the slow part
    of the boot. Settings the node cannot be built on (store.load refuses what config.merged refuses) mean the
    defaults, as a missing file does."""
    from master import store
    from master.node import MasterNode

    try:
        node = MasterNode(uart, time, store.load(_SETTINGS))
    except Exception:  # (a second failure, with the defaults, goes to run(): a retry in a second)
        node = MasterNode(uart, time, None)
    del store  # (the last reference but sys.modules and the package's)
    unload_settings()
    if net is not None:
        from master.host_link import HostLink

        node.host = HostLink(node, net[0], net[1], os.urandom, node.cfg["host_timeout_ms"], _collect)
    gc.collect()
    try:  # the display's driver and oled.build clear it (~50 ms of blocking transfers): here, before the loop starts
        # the display is the one part the robot can do without: only with room left for paths and the link
        node.oled = oled() if gc.mem_free() >= _OLED_MIN_FREE else None
    except Exception:  # (anything else a display can throw, MemoryError included: the robot runs without it)
        node.oled = None
    # Collections only when an allocation fails: a function whose frame needs more than 11 words takes it from the
    # heap and gives it back at once, every call (py/objfun.c), and the stock _boot.py's threshold (a quarter of the
    # heap) would turn that churn into ~1 ms GC pauses in the position loop.
    gc.collect()
    gc.threshold(-1)
    return node


def serve(node, passes):
    """The main loop: node.poll() as often as the CPU allows, forever (passes None) or `passes` times (tests)."""
    if passes is None:
        while True:
            node.poll()
    while passes > 0:
        node.poll()
        passes -= 1


def run():
    """The master from power-up. Returns only when the jumper is fitted (main.py then ends at the REPL). Otherwise it
    neither returns nor raises, since either would leave an interpreter at a REPL nobody can reach: any failure (a
    node that cannot be built, a stray KeyboardInterrupt) stops sending and builds the node again after _RETRY_MS
    (the old node is unreferenced by then: serve() held the only reference). Only SystemExit passes, which nothing
    in the firmware raises."""
    uart = None
    net = None
    tried = False  # the listening socket outlives a rebuilt node: made once, as the UART
    while True:
        try:
            if uart is None:
                if maintenance_requested():
                    micropython.kbd_intr(3)  # the REPL's Ctrl-C back (main.py turned it off)
                    return
                uart = take_uart()
            if not tried:
                tried = True
                net = wifi()
            serve(start(uart, net), None)
        except (Exception, KeyboardInterrupt):
            time.sleep_ms(_RETRY_MS)
