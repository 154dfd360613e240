# The master's OLED status page: the node's state as 16 x 8 characters on an SSD1306 (128 x 64), composed and drawn
# one half line (8 cells) and sent one half page (64 bytes) per call, so that no call holds the main loop for more
# than ~2-3 ms of board time (docs/oled.md).
#
# The page's text is a bytearray of character codes, composed by integer formatting of its own (no str, no float
# arithmetic: a float is read through struct into a fixed-point int, so nothing allocates on the unix port either);
# only the cells that changed are drawn, and only the half pages whose cells changed are sent. A character is one blit
# of its glyph, out of a strip drawn once by framebuf's text(), into a FrameBuffer over its row's page of the
# display's framebuffer (which clips it to the cell). The display is the frozen `ssd1306` driver's SSD1306_I2C (a
# framebuf.FrameBuffer).
import struct

import framebuf

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):  # type: ignore[misc]
        return x

WIDTH = const(128)
HEIGHT = const(64)
COLS = const(16)
ROWS = const(8)
HALVES = const(16)  # half lines (8 cells) / half pages (64 bytes), row r's left one 2r, its right one 2r + 1
PERIOD_MS = 500  # a refresh starts every 500 ms (2 Hz)
MOVING_PERIOD_MS = 2000  # while the robot drives (node.mode RUNNING): a quarter of the display's CPU
# what one step() did (the simulator charges each its cost: master_oled_line, master_oled_page)
NOTHING = 0
LINE = 1  # composed one half line and drew its changed characters
PAGE = 2  # sent one half page to the display
_RUNNING = const(3)  # node.mode while a goal is driven (MODES[3])
_HALF = const(64)  # bytes (and pixel columns) of a half page
# The characters the page can show (8 bytes of RAM each); any other code draws as '?'.
GLYPHS = b" 0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ-+./:%?"
_UNKNOWN = const(43)  # index of '?' in GLYPHS
_SPACE = const(32)
_NAN = const(-0x3FFFFFFF)  # _fixed() of a NaN
_SAT = const(0x1FFFFFFF)  # _fixed() of a value too large for it (and of an infinity), signed
# the node's modes and faults in their order (master/node.py); the host's names are ddr.protocol's
MODES = (b"BOOT", b"IDLE", b"ARMED", b"RUNNING", b"FAULT", b"ESTOP")
FAULTS = (b"NONE", b"SLAVE LOST", b"SLAVE FAILSAFE", b"SLAVE ESTOP", b"SLAVE RESET", b"REFUSED", b"NO ACK", b"CRASH",
          b"STUCK")
# goal kinds as the planner and the host tools name them, shortened to 8 characters; others show as GOAL
KINDS = (("point", b"POINT"), ("points", b"POINTS"), ("path", b"PATH"), ("circle", b"CIRCLE"),
         ("lemniscate", b"LEMNISC"), ("zigzag", b"ZIGZAG"))
# each row is composed in two parts, columns 0 .. _SPLIT[row] - 1 with its left half (the first unit) and the rest
# with its right half (the second), at a column no field crosses: 8 but for the fault's name (row 1, all of it in the
# first) and the host's frames accepted (row 7: columns 5-9)
_SPLIT = b"\x08\x10\x08\x08\x08\x08\x08\x0a"


class StatusPage:
    """The status page on `fb` (a MONO_VLSB framebuf.FrameBuffer of 128 x 64 over its bytes `fb.buffer`, as
    ssd1306.SSD1306_I2C is), sent by show_half(h) (h 0..15: fb.buffer[64 * h:64 * (h + 1)], page h // 2, columns
    64 * (h % 2) ..). step(node) does one unit of work a call. A refresh starts every period_ms, every
    moving_period_ms while node.mode is RUNNING."""

    def __init__(self, fb, show_half, period_ms=PERIOD_MS, moving_period_ms=MOVING_PERIOD_MS):
        self.fb = fb
        self.show_half = show_half
        self.period_ms = period_ms
        self.moving_period_ms = moving_period_ms
        n = len(GLYPHS)
        # the glyphs one above the other (8 wide, 8 * n high: band i is glyph i's 8 columns), and one FrameBuffer
        # per text row over its page of fb's bytes: a blit from the strip into a row is clipped to that row's 8 pixel
        # rows, so one blit of 64 pixels draws a character
        strip = framebuf.FrameBuffer(bytearray(8 * n), 8, 8 * n, framebuf.MONO_VLSB)
        for i in range(n):
            strip.text(chr(GLYPHS[i]), 0, 8 * i, 1)  # (construction only: the str is the one allocation)
        self._strip = strip
        mv = memoryview(fb.buffer)
        self._rows = [framebuf.FrameBuffer(mv[r * WIDTH:(r + 1) * WIDTH], WIDTH, 8, framebuf.MONO_VLSB)
                      for r in range(ROWS)]
        glyph = bytearray(96)  # character code - 32 -> index in GLYPHS
        for c in range(96):
            glyph[c] = _UNKNOWN
        for i in range(n):
            glyph[GLYPHS[i] - 32] = i
        self._glyph = glyph
        self.text = bytearray(COLS * ROWS)  # what fb shows, row by row (character codes)
        for i in range(COLS * ROWS):
            self.text[i] = _SPACE
        self.line = bytearray(COLS)  # the line being composed
        self._f32 = bytearray(4)
        self._goal = None  # the goal whose kind _kind holds
        self._kind = b""
        fb.fill(0)
        self._half = -1  # the half line to compose next (-1: waiting for the next refresh)
        self._send = False  # the half page of _half is due before the next half line
        self._dirty = 0xFFFF  # half pages to send even if their cells did not change: all, the first time
        self._start = 0  # ms, when the last refresh started
        self._started = False
        self.refreshes = 0

    def step(self, node):
        """At most one unit of work: NOTHING, LINE (one half line composed, its changed cells drawn: 8 at most) or
        PAGE (one half page sent). A refresh is 16 LINEs, each followed by the PAGE of that half when it changed."""
        h = self._half
        if h < 0:
            clock = node.clock
            now = clock.ticks_ms()
            if self._started:
                wait = self.moving_period_ms if node.mode == _RUNNING else self.period_ms
                late = clock.ticks_diff(now, self._start) - wait
                if late < 0:
                    return NOTHING
                # in phase unless a whole period late: then from now on
                self._start = clock.ticks_add(self._start, wait) if late < wait else now
            else:
                self._started = True
                self._start = now
            h = 0
            self._half = 0
        if self._send:
            self._send = False
            self.show_half(h)
            self._dirty &= ~(1 << h)
            self._next(h)
            return PAGE
        if self._line(node, h) or (self._dirty >> h) & 1:
            self._send = True
        else:
            self._next(h)
        return LINE

    def _next(self, h):
        if h >= HALVES - 1:
            self._half = -1
            self.refreshes += 1
        else:
            self._half = h + 1

    def _line(self, node, h):
        """Half line h: its part of the line composed, its changed cells drawn. Returns True if any changed."""
        row = h >> 1
        if h & 1:
            if _SPLIT[row] < COLS:
                self._compose_right(node, row)
        else:
            self._compose_left(node, row)
        return self._draw(row, 8 * (h & 1))

    # drawing --------------------------------------------------------------------------------------------------

    def _compose_left(self, node, row):
        """Columns 0 .. _SPLIT[row] - 1 of line `row` into self.line."""
        line = self.line
        i = 0
        n = _SPLIT[row]
        while i < n:
            line[i] = _SPACE
            i += 1
        if row == 0:
            self._put(0, MODES[node.mode] if 0 <= node.mode < len(MODES) else b"?")
        elif row == 1:
            self._put(0, b"F")
            f = node.fault
            self._put(2, FAULTS[f] if 0 <= f < len(FAULTS) else b"?")
        elif row == 2:
            line[0] = 88  # X
            self._length(7, node.odometry.x)
        elif row == 3:
            line[0] = 72  # H, degrees
            d = self._fixed(node.odometry.theta, 36669, 6)  # 10 x 180 / pi = 572.958 ~ 36669 / 64
            if d == _NAN or d == _SAT or d == -_SAT:  # (beyond 2**17 rad)
                self._put(4, b"???")
            else:
                d %= 3600
                if d > 1800:
                    d -= 3600
                self._number(7, d, 1)
        elif row == 4 or row == 5:  # the wheel's rad/s commanded (then measured by the slave: the right half)
            line[0] = 87  # W
            line[1] = 76 if row == 4 else 82  # L, R
            self._speed(8, node._wheels[row - 4])
        elif row == 6:
            link = node.link
            line[0] = 83  # S
            if link.mode < 0:
                self._put(2, b"NONE")
            else:
                self._number(6, _clip(link.age_ms(), 9999), 0)
                self._put(6, b"MS")
        else:
            host = getattr(node, "host", None)
            line[0] = 72  # H
            if host is None:
                self._put(2, b"OFF")
            else:
                line[1] = 48 + _clip(host.clients, 9)
                if host.controlled:
                    line[2] = 67  # C
                line[4] = 65  # A: frames accepted
                self._number(10, _clip(host.frames, 99999), 0)

    def _compose_right(self, node, row):
        """Columns _SPLIT[row] .. 15 of line `row` (row 1's are none) into self.line."""
        line = self.line
        i = _SPLIT[row]
        while i < COLS:
            line[i] = _SPACE
            i += 1
        if row == 0:
            goal = node.goal
            if goal is not None:
                if goal is not self._goal:
                    self._goal = goal
                    self._kind = b"GOAL"
                    k = 0
                    while k < len(KINDS):
                        if KINDS[k][0] == goal.kind:
                            self._kind = KINDS[k][1]
                        k += 1
                self._put(8, self._kind)
        elif row == 2:
            line[8] = 89  # Y
            self._length(15, node.odometry.y)
        elif row == 3:
            goal = node.goal
            if goal is not None:  # legs done / legs in all (goal.progress(), read without its tuple)
                line[8] = 71  # G
                c = self._number(16, _clip(len(goal.legs), 999), 0)
                line[c - 1] = 47  # /
                self._number(c - 1, _clip(goal.i, 999), 0)
        elif row == 4 or row == 5:
            self._speed(16, node.link.speed[row - 4])
        elif row == 6:
            link = node.link
            if link.mode >= 0:
                line[9] = 76  # L: frames lost
                self._number(16, _clip(link.frames_lost, 999999), 0)
        elif getattr(node, "host", None) is not None:  # row 7
            line[11] = 82  # R: refused
            self._number(16, _clip(node.host.refused, 9999), 0)

    def _draw(self, row, col):
        """The changed cells of columns col .. col + 7 of self.line into text and fb. Returns True if any changed."""
        line = self.line
        text = self.text
        glyph = self._glyph
        strip = self._strip
        dst = self._rows[row]  # (dst.blit(...) below is a method call; taking dst.blit would build a bound method)
        t = row * COLS + col
        end = col + 8
        changed = False
        while col < end:
            c = line[col]
            if c != text[t]:
                text[t] = c
                dst.blit(strip, 8 * col, -8 * (glyph[c - 32] if 32 <= c < 128 else _UNKNOWN))
                changed = True
            col += 1
            t += 1
        return changed

    # formatting (into self.line) -------------------------------------------------------------------------------

    def _put(self, col, name):
        line = self.line
        i = 0
        n = len(name)
        while i < n and col < COLS:
            line[col] = name[i]
            col += 1
            i += 1

    def _number(self, end, n, point):
        """n (an int) right-aligned before column `end`, with a '.' before its last `point` digits. Returns the
        first column written."""
        line = self.line
        neg = n < 0
        if neg:
            n = -n
        i = end
        k = 0
        while True:
            i -= 1
            line[i] = 48 + n % 10
            n //= 10
            k += 1
            if k == point:
                i -= 1
                line[i] = 46  # .
            if n == 0 and k > point:
                break
        if neg:
            i -= 1
            line[i] = 45  # -
        return i

    def _length(self, end, v):
        """v (m) in the 6 columns before `end`: cm to 0.1 below 10 m (-999.9), then metres with an M (-99.9M,
        -999M), clipped at 999 m."""
        mm = self._fixed(v, 1000, 0)
        if mm == _NAN:
            self._put(end - 3, b"???")
            return
        a = -mm if mm < 0 else mm
        if a < 10000:
            self._number(end, mm, 1)
            return
        self.line[end - 1] = 77  # M
        dm = (a + 50) // 100
        if dm < 1000:
            self._number(end - 1, -dm if mm < 0 else dm, 1)
            return
        m = _clip((a + 500) // 1000, 999)
        self._number(end - 1, -m if mm < 0 else m, 0)

    def _speed(self, end, v):
        """v (rad/s) to 0.1 in the 6 columns before `end`, clipped at 999.9."""
        n = self._fixed(v, 10, 0)
        if n == _NAN:
            self._put(end - 3, b"???")
            return
        self._number(end, -9999 if n < -9999 else (9999 if n > 9999 else n), 1)

    def _fixed(self, v, mul, shift):
        """round(v * mul / 2**shift) as an int, from v's single-precision bits (mul < 2**16): no float is made.
        _NAN for a NaN, +-_SAT when it would not fit (or v is infinite)."""
        b = self._f32
        struct.pack_into("<f", b, 0, v)
        e = ((b[3] & 0x7F) << 1) | (b[2] >> 7)
        neg = b[3] & 0x80
        if e == 255:
            if b[0] or b[1] or b[2] & 0x7F:
                return _NAN
            return -_SAT if neg else _SAT
        s = 150 + shift - e  # |v| * mul / 2**shift = m * mul / 2**s, m the 24-bit mantissa
        if s > 41 or e == 0:
            return 0  # below 2**-29 (or subnormal): 0 once rounded
        if s < 13:
            return -_SAT if neg else _SAT
        m = ((b[2] & 0x7F) << 16) | (b[1] << 8) | b[0] | 0x800000
        # m * mul in two halves of 12 bits, each product under 2**28 (a small int on the board)
        t = (m >> 12) * mul + (((m & 0xFFF) * mul) >> 12)  # floor(m * mul / 2**12)
        n = (t + (1 << (s - 13))) >> (s - 12)
        return -n if neg else n


def _clip(n, top):
    return 0 if n < 0 else (top if n > top else n)


class I2cPages:
    """show_half for an SSD1306 on I2C: half page h of `buffer` (64 bytes, page h // 2, columns 64 * (h % 2) ..) in
    one write of 65 bytes (the data control byte, then the 64), after one write of 7 that points the display's RAM at
    it (a command stream: control byte 0x00, then SET_COL_ADDR 0 63 or 64 127, SET_PAGE_ADDR p p). Allocation-free:
    the command, the views and the buffer list are made here."""

    def __init__(self, i2c, addr, buffer):
        self.addr = addr
        self._writeto = i2c.writeto
        self._writevto = i2c.writevto
        self._cmd = bytearray(b"\x00\x21\x00\x3f\x22\x00\x00")
        mv = memoryview(buffer)
        self._halves = [mv[h * _HALF:(h + 1) * _HALF] for h in range(HALVES)]
        self._vec = [b"\x40", None]  # (the control byte, then the half's view)

    def show(self, h):
        cmd = self._cmd
        c = (h & 1) * _HALF
        cmd[2] = c
        cmd[3] = c + _HALF - 1
        p = h >> 1
        cmd[5] = p
        cmd[6] = p
        vec = self._vec
        vec[1] = self._halves[h]
        self._writeto(self.addr, cmd)
        self._writevto(self.addr, vec)


def build(display, i2c):
    """The status page on an SSD1306 at 128 x 64 on `i2c` (display: ssd1306.SSD1306_I2C, or a stand-in with its
    constructor, `addr` and `buffer`), or None when no display answers (OSError: the robot runs without one)."""
    try:
        d = display(WIDTH, HEIGHT, i2c)
    except OSError:
        return None
    return StatusPage(d, I2cPages(i2c, d.addr, d.buffer).show)
