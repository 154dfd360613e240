# The simulated OLED: an SSD1306 on an I2C bus as the master's status page uses them (master/oled.py), its panel's
# RAM, and that RAM as a PNG. Runs under CPython and the MicroPython unix port (the PNG under CPython only).
#
# `framebuf` is built into MicroPython; under CPython this module puts sim/cpython (the stand-in, same pixels) on
# sys.path first, so import it before master.oled there.
try:
    import framebuf
except ImportError:  # CPython
    import os as _os
    import sys as _sys

    _sys.path.append(_os.path.join(_os.path.dirname(_os.path.abspath(__file__)), "cpython"))
    import framebuf

ADDR = 0x3C  # the SSD1306's I2C address (SA0 low), the driver's default
ENODEV = 19  # what SoftI2C raises when no device acknowledges its address
PNG_SCALE = 4  # each display pixel as a 4 x 4 block: 512 x 256


class SimI2c:
    """machine.SoftI2C's writeto / writevto with an SSD1306 on the bus (or none: present=False, every write raises
    OSError(ENODEV) as the port's does). The display's controller is modelled as far as the page needs: command
    streams (control byte 0x00) and single commands (0x80) with SET_COL_ADDR / SET_PAGE_ADDR, the one-argument
    commands' last values in `settings` (SET_MUX_RATIO 0xA8: the rows the panel drives, less one), and data (0x40)
    written in horizontal addressing into `ram` (128 x 8 pages, MONO_VLSB like the framebuffer). picture(): the RAM
    as the panel shows it (rows beyond the multiplex ratio dark)."""

    def __init__(self, present=True, addr=ADDR):
        self.present = present
        self.addr = addr
        self.ram = bytearray(1024)
        self.writes = 0  # transactions (start .. stop)
        self.bytes = 0  # bytes after the address byte
        self._cols = [0, 127]
        self._pages = [0, 7]
        self._col = 0
        self._page = 0
        self._cmds = bytearray()  # the command being gathered
        self.settings = {}  # one-argument command -> its last argument
        self.nack_after = None  # tests: bytes the display still acknowledges (None: all)
        self.on = True  # display on (0xAF) or off (0xAE)
        self.horizontal = True  # SET_MEM_ADDR 0x00; a powered-up panel is in page addressing, which ignores 0x21/0x22

    def power_cycle(self):
        """The panel lost power and got it back: its RAM is noise, it is off, in page addressing (SET_COL_ADDR and
        SET_PAGE_ADDR do nothing there), and its settings are the reset values (multiplex ratio 63)."""
        for i in range(len(self.ram)):
            self.ram[i] = (i * 37 + 11) & 0xFF
        self.settings = {}
        self.on = False
        self.horizontal = False
        self._cols = [0, 127]
        self._pages = [0, 7]
        self._col = self._page = 0
        self._cmds = bytearray()

    def writeto(self, addr, buf, stop=True):
        return self.writevto(addr, (buf,), stop)

    def writevto(self, addr, vector, stop=True):
        """Returns the bytes acknowledged, as SoftI2C does (all of them; nack_after: only that many more)."""
        if not self.present or addr != self.addr:
            raise OSError(ENODEV)
        self.writes += 1
        data = bytearray()
        for b in vector:
            data.extend(b)
        if self.nack_after is not None:  # the display stops acknowledging: the rest of the bytes are lost
            taken = min(len(data), self.nack_after)
            self.nack_after -= taken
            data = data[:taken]
        self.bytes += len(data)
        if not data:
            return 0
        control = data[0]
        if control == 0x40:
            for v in data[1:]:
                self._data(v)
        elif control == 0x00:
            for v in data[1:]:
                self._command(v)
        else:  # Co=1 pairs: control 0x80, one command byte
            for i in range(0, len(data) - 1, 2):
                self._command(data[i + 1])
        return len(data)

    def _command(self, v):
        self._cmds.append(v)
        c = self._cmds
        if c[0] in (0xAE, 0xAF):
            self.on = c[0] == 0xAF
        elif c[0] in (0x21, 0x22):  # SET_COL_ADDR / SET_PAGE_ADDR: start, end; the pointer goes to start
            if len(c) < 3:
                return
            if not self.horizontal:
                pass  # (page addressing ignores them)
            elif c[0] == 0x21:
                self._cols = [c[1] & 0x7F, c[2] & 0x7F]
                self._col = self._cols[0]
            else:
                self._pages = [c[1] & 7, c[2] & 7]
                self._page = self._pages[0]
        elif c[0] in (0x81, 0x20, 0xA8, 0xAD, 0xD3, 0xD5, 0xD9, 0xDA, 0xDB, 0x8D):  # one argument each
            if len(c) < 2:
                return
            self.settings[c[0]] = c[1]
            if c[0] == 0x20:
                self.horizontal = c[1] == 0
        self._cmds = bytearray()

    def picture(self):
        """The panel's 64 rows as it lights them: `ram`, with the rows past SET_MUX_RATIO's dark (a panel left at the
        8 rows a one-page driver sets shows one text row)."""
        if not self.on:
            return bytes(len(self.ram))
        rows = self.settings.get(0xA8, 63) + 1
        out = bytearray(self.ram)
        for y in range(rows, 64):
            band = (y >> 3) * 128
            bit = ~(1 << (y & 7)) & 0xFF
            for x in range(128):
                out[band + x] &= bit
        return bytes(out)

    def _data(self, v):
        self.ram[self._page * 128 + self._col] = v
        if self._col < self._cols[1]:
            self._col += 1
            return
        self._col = self._cols[0]
        self._page = self._page + 1 if self._page < self._pages[1] else self._pages[0]


class QuietI2c:
    """An I2C bus whose display acknowledges everything and keeps nothing: allocation-free (heap_lock tests, and the
    CPU benchmark's page transfer, whose wire time is costed apart: ddr.cpucal.OLED_PAGE_I2C_US)."""

    def __init__(self):
        self.writes = 0
        self.bytes = 0

    def writeto(self, addr, buf, stop=True):
        self.writes += 1
        self.bytes += len(buf)
        return len(buf)

    def writevto(self, addr, vector, stop=True):
        self.writes += 1
        n = 0
        for b in vector:
            n += len(b)
        self.bytes += n
        return n


class SimDisplay(framebuf.FrameBuffer):
    """ssd1306.SSD1306_I2C(width, height, i2c, addr) (micropython-lib's driver, frozen in the board's firmware) as far
    as the page uses it: a MONO_VLSB FrameBuffer over `buffer` (height // 8 pages of `width` bytes), with `addr`,
    write_cmd() and show(); its constructor sends the driver's initialisation (so a missing display raises OSError,
    and SET_MUX_RATIO is height - 1, as the driver's) and shows the cleared buffer."""

    def __init__(self, width, height, i2c, addr=ADDR):
        self.width = width
        self.height = height
        self.i2c = i2c
        self.addr = addr
        self.external_vcc = False
        self.pages = height // 8
        self.temp = bytearray(2)
        self.write_list = [b"\x40", None]  # (the driver's, for write_data: its heap counts as the driver's does)
        self.buffer = bytearray(self.pages * width)
        super().__init__(self.buffer, width, height, framebuf.MONO_VLSB)
        self.init_display()

    def init_display(self):
        for cmd in (0xAE, 0x20, 0x00, 0x40, 0xA1, 0xA8, self.height - 1, 0xC8, 0xD3, 0x00, 0xDA,
                    0x02 if self.width > 2 * self.height else 0x12, 0xD5, 0x80, 0xD9, 0xF1, 0xDB, 0x30, 0x81, 0xFF,
                    0xA4, 0xA6, 0xAD, 0x30, 0x8D, 0x14, 0xAF):
            self.write_cmd(cmd)
        self.fill(0)
        self.show()

    def write_cmd(self, cmd):
        self.temp[0] = 0x80  # Co=1, D/C#=0
        self.temp[1] = cmd
        self.i2c.writeto(self.addr, self.temp)

    def show(self):
        for cmd in (0x21, 0, self.width - 1, 0x22, 0, self.pages - 1):
            self.write_cmd(cmd)
        self.write_list[1] = self.buffer
        self.i2c.writevto(self.addr, self.write_list)


def png_bytes(ram, width=128, height=64, scale=PNG_SCALE):
    """A width x height MONO_VLSB page (the SSD1306's RAM) as a PNG: 8-bit grey, lit pixels white, each pixel a
    scale x scale block. CPython only."""
    import struct
    import zlib

    rows = []
    for y in range(height):
        band = (y >> 3) * width
        bit = 1 << (y & 7)
        row = bytearray()
        for x in range(width):
            row.extend((b"\xff" if ram[band + x] & bit else b"\x00") * scale)
        rows.extend([b"\x00" + bytes(row)] * scale)  # filter type 0 per scanline

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    head = struct.pack(">IIBBBBB", width * scale, height * scale, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", head) + chunk(b"IDAT", zlib.compress(b"".join(rows), 9))
            + chunk(b"IEND", b""))


def write_png(path, ram, scale=PNG_SCALE):
    """png_bytes(ram) to path, atomically (a temporary file beside it, then os.replace). Returns path."""
    import os
    import tempfile

    data = png_bytes(ram, scale=scale)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".oled-", suffix=".png", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)  # (mkstemp's file is owner-only: a picture is for anyone to look at)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
