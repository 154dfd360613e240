# Stand-in for the ESP8266 port's `network` under the MicroPython unix port: the WLAN calls the master's board.py
# makes, logged in world.log ("WLAN(STA).active(True)", "WLAN(STA).connect('ssid', <password>)"). The TCP socket
# itself is the unix port's own, on localhost.
import world

STA_IF = 0
AP_IF = 1
_NAMES = ("STA", "AP")


class WLAN:
    def __init__(self, interface):
        self.name = _NAMES[interface]

    def active(self, on=None):
        if on is not None:
            world.log.append("WLAN(%s).active(%s)" % (self.name, bool(on)))
        return True

    def connect(self, ssid, password):
        world.log.append("WLAN(%s).connect(%r, <%d-char password>)" % (self.name, ssid, len(password)))

    def isconnected(self):
        return False
