# The robot server's extras, in-process and stepped: the slave's UART tap carries both boards' frames to a pty
# (read-only), and the OLED page is written as a PNG whenever the panel changed.
import os
import zlib

from common import frame
from common import messages as M
from sim.endpoint import OledPng, UartTap
from sim.robot_sim import RobotSim


def test_the_uart_tap_carries_both_boards_frames_and_takes_no_input():
    r = RobotSim()
    tap = UartTap(r.slave.up, r.slave.down)
    try:
        got = []
        p = frame.Parser(lambda i, s, f, b, n: got.append(i), M.SCHEMAS, M.UART_SIZES)
        fd = os.open(tap.path, os.O_RDWR | os.O_NONBLOCK)
        try:
            os.write(fd, b"\x00garbage typed into the tap\x00")
            r.run(0.5)
            tap.drain()
            p.feed(os.read(fd, 65536))
        finally:
            os.close(fd)
        assert M.TELEMETRY in got and M.GET_CONFIG in got and M.CONFIG in got, got  # the slave's and the master's
        assert p.rejected() == 0 and tap.dropped == 0
        assert r.slave.node.parser.rejected() == 0  # nothing typed reached the slave
    finally:
        tap.close()


def test_the_oled_page_is_written_as_a_png_when_it_changes(tmp_path):
    r = RobotSim(oled=True)
    png = OledPng(str(tmp_path / "page.png"), r.master.i2c)
    r.run(0.8)
    png.update()
    first = (tmp_path / "page.png").read_bytes()
    assert first.startswith(b"\x89PNG\r\n\x1a\n") and png.writes == 1
    png.update()
    assert png.writes == 1  # nothing changed on the panel: not written again
    assert any(r.master.i2c.ram)  # the page shows something (BOOT/IDLE text)
    assert zlib.decompress(first[first.index(b"IDAT") + 4:first.index(b"IEND") - 8])  # a whole image
