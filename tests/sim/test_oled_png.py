# The simulated OLED's picture (sim/oled_display.py): the panel's RAM as a PNG, 4x scaled, written atomically.
import struct
import zlib

from sim import oled_display as D


def _decode(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    at, chunks = 8, {}
    while at < len(data):
        n = struct.unpack(">I", data[at:at + 4])[0]
        kind = data[at + 4:at + 8]
        chunks[kind] = chunks.get(kind, b"") + data[at + 8:at + 8 + n]
        assert struct.unpack(">I", data[at + 8 + n:at + 12 + n])[0] == zlib.crc32(kind + data[at + 8:at + 8 + n])
        at += 12 + n
    w, h, depth, colour = struct.unpack(">IIBB", chunks[b"IHDR"][:10])
    raw = zlib.decompress(chunks[b"IDAT"])
    rows = [raw[y * (w + 1) + 1:(y + 1) * (w + 1)] for y in range(h)]
    return w, h, depth, colour, rows


def test_the_page_becomes_a_4x_png_with_lit_pixels_white(tmp_path):
    ram = bytearray(1024)
    ram[0] = 0x01  # pixel (0, 0)
    ram[7 * 128 + 127] = 0x80  # pixel (127, 63)
    path = D.write_png(str(tmp_path / "oled.png"), ram)
    w, h, depth, colour, rows = _decode(open(path, "rb").read())
    assert (w, h, depth, colour) == (512, 256, 8, 0)
    assert rows[0][:5] == b"\xff\xff\xff\xff\x00" and rows[3][:4] == b"\xff" * 4 and rows[4][:4] == b"\x00" * 4
    assert rows[255][-4:] == b"\xff" * 4 and rows[251][-4:] == b"\x00" * 4
    assert sum(r.count(255) for r in rows) == 2 * 16
    assert [p.name for p in tmp_path.iterdir()] == ["oled.png"]  # no temporary left behind
