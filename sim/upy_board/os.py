# Stand-in for the ESP8266 port's `os` under the MicroPython unix port: dupterm moves the REPL on and off UART0 of
# the simulated board (world.py; slot 1 holds UART0 after every reset, ports/esp8266/main.c); files are the unix
# port's own (remove, rename, stat, ...), in the directory the test runs in.
from uos import *  # noqa: F401,F403

import world


def dupterm(stream, index=0):
    return world.dupterm(stream, index)
