# The master's OLED status page: the node's state as 16 x 8 characters on an SSD1306 (128 x 64), composed one half
# line (8 cells), drawn one half line and sent one half page (64 bytes) per call, so that no call holds the main loop
# for more than ~2-3 ms of board time (docs/oled.md).
#
# The page's text is a bytearray of character codes, composed by integer formatting of its own (no str, no float
# arithmetic: a float is read through struct into a fixed-point int, so nothing allocates on the unix port either);
# only the half lines whose cells changed are drawn and sent. The picture lives in the display's RAM, not in ours:
# the frozen `ssd1306` driver's SSD1306_I2C (a framebuf.FrameBuffer) is made one page high, 128 bytes instead of the
# whole screen's 1024, and the panel is then set to its 64 rows. A half line is drawn into its half of that page
# buffer (one blit per character, of its glyph out of a strip drawn once by framebuf's text(): the buffer clips it
# to the cell) and sent at once to its place on the panel, before the next half line reuses the buffer.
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
LINE = 1  # composed one half line and compared it with what the panel shows
PAGE = 2  # sent one half page to the display
DRAW = 3  # drew a changed half line into the page buffer (its PAGE follows)
INIT = 4  # set the panel up again after a failed transfer (the driver's initialisation, then the 64 rows)
_RUNNING = const(3)  # node.mode while a goal is driven (MODES' fourth)
_HALF = const(64)  # bytes (and pixel columns) of a half page
_EIO = const(5)
_DRAW_DUE = const(1)  # (StatusPage._due)
_SEND_DUE = const(2)
_INIT_DUE = const(3)  # (while no refresh is under way: a transfer failed, the next refresh sets the panel up first)
# The characters the page can show (8 bytes of RAM each); any other code draws as '?'.
GLYPHS = b" 0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ-+./:%?"
_UNKNOWN = const(43)  # index of '?' in GLYPHS
_SPACE = const(32)
_NAN = const(-0x3FFFFFFF)  # _fixed() of a NaN
_SAT = const(0x1FFFFFFF)  # _fixed() of a value too large for it (and of an infinity), signed
# Names as fixed-width fields of one bytes constant each (in flash; a tuple of bytes would be an object per name in
# RAM), space-padded: the node's modes and faults in their order (master/node.py; the host's names are
# ddr.protocol's), and the goal kinds of KINDS (the planner's and host tools' names) shortened to 7; others: GOAL.
MODES = b"BOOT   IDLE   ARMED  RUNNINGFAULT  ESTOP  "
_MODE_W = const(7)
FAULTS = b"NONE          SLAVE LOST    SLAVE FAILSAFE" b"SLAVE ESTOP   SLAVE RESET   REFUSED       " \
         b"NO ACK        CRASH         STUCK         "
_FAULT_W = const(14)
KINDS = ("point", "points", "path", "circle", "lemniscate", "zigzag")
KIND_NAMES = b"POINT  POINTS PATH   CIRCLE LEMNISCZIGZAG "
_KIND_W = const(7)
# each row is composed in two parts, columns 0 .. _SPLIT[row] - 1 with its left half (the first unit) and the rest
# with its right half (the second), at a column no field crosses: 8 but for the fault's name (row 1, all of it in the
# first) and the host's frames accepted (row 7: columns 5-9)
_SPLIT = b"\x08\x10\x08\x08\x08\x08\x08\x0a"
# the panel's own settings for 64 rows, which the driver, made one page high, set for 8: SET_MUX_RATIO 63,
# SET_COM_PIN_CFG alternative (a command stream: control byte 0x00)
_PANEL_64 = b"\x00\xa8\x3f\xda\x12"


class StatusPage:
    """The status page on `fb`, one page of the display (a MONO_VLSB framebuf.FrameBuffer of 128 x 8 over its 128
    bytes `fb.buffer`, as ssd1306.SSD1306_I2C made 8 pixels high is), sent by show_half(h) (h 0..15: the half of
    fb.buffer that h % 2 says, to page h // 2 of the panel at columns 64 * (h % 2) ..). step(node) does one unit of
    work a call. A refresh starts every period_ms, every moving_period_ms while node.mode is RUNNING."""

    def __init__(self, fb, show_half, reinit, period_ms, moving_period_ms):
        self.fb = fb
        self.show_half = show_half
        self.reinit = reinit  # sets the panel up as build() did (or None): after a failure it may have lost power
        self.period_ms = period_ms
        self.moving_period_ms = moving_period_ms
        n = len(GLYPHS)
        # the glyphs one above the other (8 wide, 8 * n high: band i is glyph i's 8 columns): a blit of the strip
        # into fb, 8 pixels high, is clipped to fb's rows, so one blit of 64 pixels draws a character
        buf = bytearray(8 * n)
        # drawn side by side with one text() call: a MONO_VLSB byte is a column of 8 pixels, so the glyphs 8 high and
        # 8 * n wide are the same bytes as the strip (one str, no name per character interned)
        framebuf.FrameBuffer(buf, 8 * n, 8, framebuf.MONO_VLSB).text(str(GLYPHS, "ascii"), 0, 0, 1)
        self._strip = framebuf.FrameBuffer(buf, 8, 8 * n, framebuf.MONO_VLSB)
        glyph = bytearray(96)  # character code - 32 -> index in GLYPHS
        for c in range(96):
            glyph[c] = _UNKNOWN
        for i in range(n):
            glyph[GLYPHS[i] - 32] = i
        self._glyph = glyph
        self.text = bytearray(COLS * ROWS)  # what the panel shows, row by row (character codes)
        for i in range(COLS * ROWS):
            self.text[i] = _SPACE
        self.line = bytearray(COLS)  # the line being composed
        self._f32 = bytearray(4)
        self._goal = None  # the goal whose kind _kind holds (an index in KINDS, -1: none of them)
        self._kind = -1
        self._half = -1  # the half line to compose next (-1: waiting for the next refresh)
        self._due = 0  # what half line _half needs before the next one: 0 nothing, _DRAW_DUE (it changed), _SEND_DUE
        self._dirty = 0xFFFF  # half pages to send even if their cells did not change: all, the first time
        self._start = None  # ms, when the last refresh started (None: none yet)
        self.refreshes = 0
        self.errors = 0  # half pages the bus or the display failed to take

    def step(self, node):
        """At most one unit of work: NOTHING, LINE (one half line composed and compared), DRAW (a changed one drawn
        into fb) or PAGE (that half page sent). A refresh is 16 LINEs, each followed by a DRAW and the PAGE of that
        half when it changed."""
        h = self._half
        if h < 0:
            clock = node.clock
            now = clock.ticks_ms()
            if self._start is not None:
                wait = self.moving_period_ms if node.mode == _RUNNING else self.period_ms
                late = clock.ticks_diff(now, self._start) - wait
                if late < 0:
                    return NOTHING
                # in phase unless a whole period late: then from now on
                self._start = clock.ticks_add(self._start, wait) if late < wait else now
            else:
                self._start = now
            if self._due == _INIT_DUE:  # the last refresh stopped at a failed transfer
                try:
                    if self.reinit is not None:
                        self.reinit()
                except OSError:
                    self.errors += 1
                    return NOTHING  # still not answering (at its first byte, in well under a ms): again in a period
                self._due = 0
                self._dirty = 0xFFFF
                self._half = 0
                return INIT
            # each refresh sends one half more, in turn, changed or not: a panel that lost its RAM (a brown-out, a
            # byte the bus lost unnoticed) shows the whole page again within 16 refreshes (8 s at rest)
            self._dirty |= 1 << (self.refreshes & 15)
            h = 0
            self._half = 0
        due = self._due
        if due == _SEND_DUE:
            self._due = 0
            try:
                self.show_half(h)
            except OSError:  # a loose wire, a display that stopped answering or lost power: the robot goes on
                self.errors += 1
                self._dirty = 0xFFFF  # what the panel shows is not known now: every half again,
                self._due = _INIT_DUE  # after setting it up again, in the next refresh; none of this one's rest
                self._half = -1
                return PAGE
            self._dirty &= ~(1 << h)
            self._next(h)
            return PAGE
        row = h >> 1
        if due == _DRAW_DUE:
            self._cells(row, 8 * (h & 1))
            self._due = _SEND_DUE
            return DRAW
        if h & 1:
            if _SPLIT[row] < COLS:
                self._compose_right(node, row)
        else:
            self._compose_left(node, row)
        if self._changed(row, 8 * (h & 1)) or (self._dirty >> h) & 1:
            self._due = _DRAW_DUE
        else:
            self._next(h)
        return LINE

    def _next(self, h):
        if h >= HALVES - 1:
            self._half = -1
            self.refreshes += 1
        else:
            self._half = h + 1

    def _compose_left(self, node, row):
        """Columns 0 .. _SPLIT[row] - 1 of line `row` into self.line."""
        line = self.line
        i = 0
        n = _SPLIT[row]
        while i < n:
            line[i] = _SPACE
            i += 1
        if row == 0:
            self._name(0, MODES, _MODE_W, node.mode)
        elif row == 1:
            line[0] = 70  # F
            self._name(2, FAULTS, _FAULT_W, node.fault)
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
                    self._kind = -1
                    k = 0
                    while k < len(KINDS):
                        if KINDS[k] == goal.kind:
                            self._kind = k
                        k += 1
                if self._kind < 0:
                    self._put(8, b"GOAL")
                else:
                    self._name(8, KIND_NAMES, _KIND_W, self._kind)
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

    def _changed(self, row, col):
        """Columns col .. col + 7 of self.line into text. Returns True if any of them changed."""
        line = self.line
        text = self.text
        t = row * COLS + col
        end = col + 8
        changed = False
        while col < end:
            c = line[col]
            if c != text[t]:
                text[t] = c
                changed = True
            col += 1
            t += 1
        return changed

    def _cells(self, row, col):
        """The 8 cells of text at row, columns col .. col + 7, into their half of fb (the page buffer)."""
        text = self.text
        glyph = self._glyph
        strip = self._strip
        fb = self.fb  # (fb.blit(...) below is a method call; taking fb.blit would build a bound method)
        t = row * COLS + col
        end = col + 8
        while col < end:
            c = text[t]
            fb.blit(strip, 8 * col, -8 * (glyph[c - 32] if 32 <= c < 128 else _UNKNOWN))
            col += 1
            t += 1

    # formatting (into self.line) -------------------------------------------------------------------------------

    def _put(self, col, name):
        line = self.line
        i = 0
        n = len(name)
        while i < n and col < COLS:
            line[col] = name[i]
            col += 1
            i += 1

    def _name(self, col, table, width, k):
        """Name k of `table` (fields of `width` bytes, space-padded) from column col; '?' if it has no such name."""
        if not 0 <= k < len(table) // width:
            self.line[col] = 63  # ?
            return
        line = self.line
        i = k * width
        end = i + width
        while i < end and col < COLS:
            line[col] = table[i]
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
    """show_half for an SSD1306 on I2C: the half of the page buffer `buffer` (128 bytes) that h % 2 says, to page
    h // 2 at columns 64 * (h % 2) .., in one write of 65 bytes (the data control byte, then the 64), after one write
    of 7 that points the display's RAM at it (a command stream: control byte 0x00, then SET_COL_ADDR 0 63 or 64 127,
    SET_PAGE_ADDR p p). Raises OSError when the display does not acknowledge every byte (SoftI2C returns the ACKs it
    got, and raises itself when nobody answers the address). Allocation-free when it succeeds: the command, the two
    views and the buffer list are made here."""

    def __init__(self, i2c, display):
        self._display = display
        self.addr = display.addr
        self._writeto = i2c.writeto
        self._writevto = i2c.writevto
        self._cmd = bytearray(b"\x00\x21\x00\x3f\x22\x00\x00")
        mv = memoryview(display.buffer)
        self._halves = [mv[:_HALF], mv[_HALF:2 * _HALF]]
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
        vec[1] = self._halves[h & 1]
        if self._writeto(self.addr, cmd) != 7 or self._writevto(self.addr, vec) != _HALF + 1:
            raise OSError(_EIO)

    def reinit(self):
        """The panel set up as build() left it: the driver's own initialisation (display on, charge pump, addressing:
        a panel that lost power has none of them) and the 64 rows; the page's next refresh sends every half. About
        6 ms of transfers and 7.5 of Python (8.5 and 9 at the pessimistic end), in one unit: only after a failure.
        Raises OSError if the display does not take it."""
        self._display.init_display()  # (it ends with fill(0) and show(): page 0 cleared)
        if self._writeto(self.addr, _PANEL_64) != len(_PANEL_64):
            raise OSError(_EIO)


def build(display, i2c):
    """The status page on an SSD1306 of 128 x 64 on `i2c` (display: ssd1306.SSD1306_I2C, or a stand-in with its
    constructor and its `addr` and `buffer`), or None when no display answers (OSError: the robot runs without one).
    The driver is made one page high (its buffer: 128 bytes) and the panel then set for its 64 rows; the driver's
    constructor has cleared page 0 and the others are cleared here (~50 ms, once, at boot: no power-up noise while
    the first refresh builds the page)."""
    try:
        d = display(WIDTH, 8, i2c)
        if i2c.writeto(d.addr, _PANEL_64) != len(_PANEL_64):
            return None
        pages = I2cPages(i2c, d)
        for h in range(2, HALVES):  # (the buffer is the driver's cleared page)
            pages.show(h)
    except OSError:
        return None
    return StatusPage(d, pages.show, pages.reinit, PERIOD_MS, MOVING_PERIOD_MS)
