# Shared set-up for the OLED status page's tests (CPython and the MicroPython unix port): a node as the page reads it,
# known states of it, and a drawing that exercises every framebuf call the stand-in has (tests/test_oled_upy.py
# compares its pixels, and the page's, with the real framebuf's under the unix port).
from sim import oled_display as D  # noqa: F401  (first: under CPython it puts the framebuf stand-in on the path)
from master import goal as G
from master import oled
from sim.hal import SimClock


class Odometry:
    def __init__(self, x=0.0, y=0.0, theta=0.0):
        self.x = x  # m
        self.y = y
        self.theta = theta  # rad, unwrapped


class Link:
    def __init__(self, clock):
        self.clock = clock
        self.mode = 1  # the slave's (-1: never heard)
        self.speed = [0.0, 0.0]  # rad/s measured
        self.frames_lost = 0
        self.heard_ms = clock.ticks_ms()

    def age_ms(self):
        return self.clock.ticks_diff(self.clock.ticks_ms(), self.heard_ms)


class Host:
    def __init__(self, clients=0, frames=0, refused=0, controlled=False):
        self.clients = clients
        self.frames = frames
        self.refused = refused
        self.controlled = controlled


class Node:
    """What StatusPage.step reads of a MasterNode. No `host` attribute until one is given (the host link may be
    missing altogether)."""

    def __init__(self, clock=None):
        self.clock = clock or SimClock(0)
        self.mode = 1
        self.fault = 0
        self.goal = None
        self.odometry = Odometry()
        self.link = Link(self.clock)
        self._wheels = [0.0, 0.0]  # rad/s commanded


def known(state):
    """Node in one of the known states: "running" (a zig-zag under way, a host in control), "extremes" (values
    beyond every field, negative, NaN), "fault"."""
    n = Node(SimClock(1000000))
    if state == "running":
        n.mode = 3
        n.goal = G.Goal("zigzag", [0, 1, 2, 3, 4])
        n.goal.i = 2
        n.odometry = Odometry(1.2345, -0.5, 7.0)
        n._wheels[0] = 12.34
        n._wheels[1] = -8.0
        n.link.speed[0] = 12.25
        n.link.speed[1] = -7.96
        n.link.frames_lost = 17
        n.clock.advance_to(n.clock.now_us + 20000)
        n.host = Host(2, 4321, 5, True)
    elif state == "extremes":
        n.mode = 9
        n.fault = 42
        n.goal = G.Goal("spiral", [0] * 1200)
        n.goal.i = 1100
        n.odometry = Odometry(-12.345, 5000.0, float("nan"))
        n._wheels[0] = 1e9
        n._wheels[1] = float("-inf")
        n.link.speed[0] = float("nan")
        n.link.speed[1] = -0.04
        n.link.frames_lost = 10 ** 7
        n.clock.advance_to(n.clock.now_us + 60000000)
        n.host = Host(12, 10 ** 6, 10 ** 5, False)
    elif state == "fault":
        n.mode = 4
        n.fault = 2
        n.odometry = Odometry(-999.0, 0.0, -3.14159)
        n.link.mode = -1
    return n


KNOWN = ("running", "extremes", "fault")


def refreshed(n, bus=None):
    """A StatusPage on a SimDisplay, refreshed once for node n (its units run to the end). Returns the page."""
    page = oled.build(D.SimDisplay, bus or D.SimI2c())
    while True:
        page.step(n)
        if page.refreshes:
            return page


def scribble(framebuf):
    """A 40 x 20 MONO_VLSB drawing by every call of framebuf that the stand-in has, clipped at every edge. Returns
    the buffer."""
    buf = bytearray(40 * 3)
    f = framebuf.FrameBuffer(buf, 40, 20, framebuf.MONO_VLSB)
    f.fill(0)
    f.rect(-3, -2, 12, 9, 1)
    f.rect(30, 12, 20, 20, 1, True)
    f.fill_rect(5, 5, 4, 30, 1)
    f.hline(-5, 18, 60, 1)
    f.vline(37, -4, 10, 1)
    f.pixel(0, 19, 1)
    f.pixel(39, 0, 1)
    f.pixel(12, 7, 0)
    f.pixel(-1, 3, 1)
    f.text("Az~\x01", 11, 3, 1)
    f.text("9", -3, 14, 1)
    src_buf = bytearray(16 * 2)
    src = framebuf.FrameBuffer(src_buf, 16, 10, framebuf.MONO_VLSB)
    src.fill(0)
    src.text("ok", 0, 1, 1)
    src.rect(0, 0, 16, 10, 1)
    f.blit(src, 25, -3)
    f.blit(src, -4, 9, 0)
    f.blit(src, 14, 11, 1)
    f.fill_rect(20, 0, 3, 3, 0)
    return buf


def page_text(page):
    return [bytes(page.text[16 * r:16 * r + 16]) for r in range(8)]
