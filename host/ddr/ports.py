# Which serial port a board command talks to when no --port is given (the one USB serial port present, or a
# one-line error naming what was found), and what to tell a user when a port goes away.
from ddr.errors import DdrError

EXAMPLES = "/dev/ttyUSB0, COM3, socket://robot:2323"


def usb_ports():
    """Device names of the USB serial adapters present (those with a USB vendor id), sorted."""
    from serial.tools import list_ports

    return sorted(p.device for p in list_ports.comports() if p.vid is not None)


def default_port(found=None):
    """The one USB serial port, or DdrError saying there is none or naming the several (choose with --port)."""
    found = usb_ports() if found is None else found
    if len(found) == 1:
        return found[0]
    if not found:
        raise DdrError("no USB serial port found: plug the board in, or give --port URL (e.g. %s)" % EXAMPLES)
    raise DdrError("several USB serial ports found (%s): choose one with --port" % ", ".join(found))


# what pyserial and the OS say when an adapter is pulled out or a connection closes
_GONE = ("returned no data", "socket disconnected", "Input/output error", "Broken pipe", "Connection reset")


def plain_reason(text):
    """'device disconnected' for the ways pyserial reports an unplugged adapter or a closed socket; else text."""
    return "device disconnected" if any(w in text for w in _GONE) else text
