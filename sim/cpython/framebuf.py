# CPython stand-in for MicroPython's built-in `framebuf` (MONO_VLSB only): the pixels the firmware draws on the board.
#
# This folder is put on sys.path by sim/oled_display.py under CPython only (the MicroPython unix port has the real
# module, which this must never shadow). The semantics follow extmod/modframebuf.c of v1.28: clipping, blit's key,
# text() drawing only set pixels. The font is not copied into the repository: it is read back from the real framebuf
# of the unix port (.venv/bin/micropython) the first time text() runs, and cached in build/framebuf_font.bin.
import os
import shutil
import subprocess
import sys

MONO_VLSB = 0  # the only format here (its value on the board too)

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FONT_CACHE = os.path.join(_ROOT, "build", "framebuf_font.bin")
_FIRST = 32  # the font covers codes 32..127; any other byte draws as 127 (modframebuf.c)
_LAST = 127
# Run by the unix port: every glyph drawn by the real text() into an 8x8 MONO_VLSB buffer, whose 8 bytes are then the
# glyph's 8 columns (bit 0 at the top).
_DUMP = (
    "import framebuf, binascii\n"
    "b = bytearray(8)\n"
    "f = framebuf.FrameBuffer(b, 8, 8, framebuf.MONO_VLSB)\n"
    "out = bytearray()\n"
    "for c in range(%d, %d):\n"
    "    f.fill(0)\n"
    "    f.text(chr(c), 0, 0, 1)\n"
    "    out.extend(b)\n"
    "print(binascii.hexlify(out).decode())\n" % (_FIRST, _LAST + 1))
_font = None


def _micropython():
    here = os.path.join(os.path.dirname(sys.executable), "micropython")
    return here if os.path.exists(here) else shutil.which("micropython")


def font():
    """The 8x8 font as 8 column bytes per glyph, codes 32..127 (768 bytes), from the cache or the unix port."""
    global _font
    if _font is not None:
        return _font
    want = 8 * (_LAST - _FIRST + 1)
    try:
        with open(FONT_CACHE, "rb") as f:
            data = f.read()
    except OSError:
        data = b""
    if len(data) != want:
        exe = _micropython()
        if exe is None:
            raise RuntimeError("framebuf stand-in: the MicroPython unix port (micropython) is not installed, and its "
                               "font is needed once: run `make`")
        p = subprocess.run([exe, "-c", _DUMP], capture_output=True, text=True, timeout=60,
                           env=dict(os.environ, MICROPYPATH=""))
        data = bytes.fromhex(p.stdout.strip()) if p.returncode == 0 else b""
        if len(data) != want:
            raise RuntimeError("framebuf stand-in: %s did not render the font (exit %d): %s"
                               % (exe, p.returncode, (p.stderr or p.stdout).strip()[-200:]))
        os.makedirs(os.path.dirname(FONT_CACHE), exist_ok=True)
        tmp = "%s.%d.tmp" % (FONT_CACHE, os.getpid())
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, FONT_CACHE)
    _font = data
    return data


class FrameBuffer:
    """FrameBuffer(buffer, width, height, format, stride=width) over a writable buffer, MONO_VLSB: byte
    (y // 8) * stride + x holds column x of the 8-row band y // 8, bit y % 8 (bit 0 at the top)."""

    def __init__(self, buffer, width, height, format, stride=None):
        if format != MONO_VLSB:
            raise ValueError("invalid format (the CPython stand-in has MONO_VLSB only)")
        if stride is None:
            stride = width
        self._buf = memoryview(buffer).cast("B")
        if width < 1 or height < 1 or stride < width or len(self._buf) < ((height + 7) // 8) * stride:
            raise ValueError("buffer too small")
        self.width = width
        self.height = height
        self.stride = stride

    def _set(self, x, y, c):
        i = (y >> 3) * self.stride + x
        m = 1 << (y & 7)
        b = self._buf
        b[i] = (b[i] | m) if c else (b[i] & ~m & 0xFF)

    def _get(self, x, y):
        return (self._buf[(y >> 3) * self.stride + x] >> (y & 7)) & 1

    def pixel(self, x, y, c=None):
        if not (0 <= x < self.width and 0 <= y < self.height):
            return None
        if c is None:
            return self._get(x, y)
        self._set(x, y, c)
        return None

    def fill_rect(self, x, y, w, h, c):
        if h < 1 or w < 1 or x + w <= 0 or y + h <= 0 or y >= self.height or x >= self.width:
            return
        xend = min(self.width, x + w)
        yend = min(self.height, y + h)
        for yy in range(max(y, 0), yend):
            for xx in range(max(x, 0), xend):
                self._set(xx, yy, c)

    def fill(self, c):
        if self.stride != self.width or self.height & 7:
            self.fill_rect(0, 0, self.width, self.height, c)
            return
        n = (self.height >> 3) * self.stride
        self._buf[:n] = (b"\xff" if c else b"\x00") * n

    def hline(self, x, y, w, c):
        self.fill_rect(x, y, w, 1, c)

    def vline(self, x, y, h, c):
        self.fill_rect(x, y, 1, h, c)

    def rect(self, x, y, w, h, c, f=False):
        if f:
            self.fill_rect(x, y, w, h, c)
            return
        self.fill_rect(x, y, w, 1, c)
        self.fill_rect(x, y + h - 1, w, 1, c)
        self.fill_rect(x, y, 1, h, c)
        self.fill_rect(x + w - 1, y, 1, h, c)

    def text(self, s, x, y, c=1):
        data = font()
        for ch in (s.encode() if isinstance(s, str) else bytes(s)):
            if ch < _FIRST or ch > _LAST:
                ch = _LAST
            base = (ch - _FIRST) * 8
            for j in range(8):
                if 0 <= x < self.width:
                    col = data[base + j]
                    yy = y
                    while col:
                        if col & 1 and 0 <= yy < self.height:
                            self._set(x, yy, c)
                        col >>= 1
                        yy += 1
                x += 1

    def blit(self, src, x, y, key=-1, palette=None):
        if not isinstance(src, FrameBuffer):
            raise TypeError("the CPython stand-in blits FrameBuffers only")
        if x >= self.width or y >= self.height or -x >= src.width or -y >= src.height:
            return
        x0, y0, x1, y1 = max(0, x), max(0, y), max(0, -x), max(0, -y)
        x0end = min(self.width, x + src.width)
        y0end = min(self.height, y + src.height)
        if key == -1 and palette is None and not (y0 | y1 | (y0end - y0)) & 7:
            # whole bands on both sides: column bytes copy as they are (same pixels as the loop below, faster)
            n = x0end - x0
            for band in range((y0end - y0) >> 3):
                d = ((y0 >> 3) + band) * self.stride + x0
                s = ((y1 >> 3) + band) * src.stride + x1
                self._buf[d:d + n] = src._buf[s:s + n]
            return
        while y0 < y0end:
            cx1 = x1
            for cx0 in range(x0, x0end):
                col = src._get(cx1, y1)
                if palette is not None:
                    col = palette._get(col, 0)
                if col != key:
                    self._set(cx0, y0, col)
                cx1 += 1
            y0 += 1
            y1 += 1
