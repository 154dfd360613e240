# The master's OLED status page (master/oled.py): the characters of known states, fields clipped rather than
# overflowing, one unit of work per step (a half line: 8 cells at most; a half page), only changed half pages sent,
# the refresh period (and the longer one while the robot drives), the pixels as framebuf's text() draws them, what
# reaches the display (a page buffer of one page, the panel set for its 64 rows), and no display at all.
from oled_rig import D, G, Host, Node, known, page_text, refreshed
from master import oled
from sim.hal import SimClock


def test_a_running_state_reads_as_expected():
    assert page_text(refreshed(known("running"))) == [
        b"RUNNING ZIGZAG  ",
        b"F NONE          ",
        b"X 123.5 Y -50.0 ",  # cm
        b"H  41.1 G    2/5",  # 7 rad = 401.07 degrees, wrapped; legs done / legs
        b"WL  12.3    12.3",  # rad/s commanded, measured (12.25 rounds away from zero)
        b"WR  -8.0    -8.0",
        b"S   20MS L    17",  # the slave heard 20 ms ago, 17 frames lost
        b"H2C A 4321 R   5",  # 2 clients, one in control, frames accepted, refused
    ]


def test_values_beyond_their_fields_are_clipped_and_nan_shows_as_question_marks():
    assert page_text(refreshed(known("extremes"))) == [
        b"?       GOAL    ",  # a mode the page has no name for; a goal kind it does not know
        b"F ?             ",
        b"X-12.3M Y  999M ",  # metres with an M from 10 m on, clipped at 999 m
        b"H   ??? G999/999",
        b"WL 999.9     ???",  # 1e9 clipped; NaN
        b"WR-999.9     0.0",  # -inf clipped; -0.04 rounds to 0.0, with no minus sign
        b"S 9999MS L999999",
        b"H9  A99999 R9999",
    ]


def test_a_fault_and_no_links():
    assert page_text(refreshed(known("fault"))) == [
        b"FAULT           ",
        b"F SLAVE FAILSAFE",
        b"X -999M Y   0.0 ",
        b"H 180.0         ",  # -3.14159 rad: -179.99980 degrees, rounded to -180.0, wrapped to (-180, 180]
        b"WL   0.0     0.0",
        b"WR   0.0     0.0",
        b"S NONE          ",  # never heard
        b"H OFF           ",  # no `host` attribute at all
    ]


def test_every_mode_and_fault_has_its_name():
    n = Node()
    names = []
    for mode in range(6):
        n.mode = mode
        n.fault = mode + 3
        t = page_text(refreshed(n))
        names.append((t[0].rstrip(), t[1].rstrip()))
    assert names == [(b"BOOT", b"F SLAVE ESTOP"), (b"IDLE", b"F SLAVE RESET"), (b"ARMED", b"F REFUSED"),
                     (b"RUNNING", b"F NO ACK"), (b"FAULT", b"F CRASH"), (b"ESTOP", b"F STUCK")]
    assert len(oled.MODES) == 6 * 7 and len(oled.FAULTS) == 9 * 14 and len(oled.KIND_NAMES) == 7 * len(oled.KINDS)


def test_small_and_negative_numbers():
    n = Node()
    n.odometry.x = -0.00049  # rounds to -0.0 cm: shown as 0.0
    n.odometry.y = -9.99949  # the last cm figure before metres
    n.odometry.theta = -0.5
    n._wheels[0] = -0.05  # rounds away from zero
    n._wheels[1] = 1e-30
    t = page_text(refreshed(n))
    assert t[2] == b"X   0.0 Y-999.9 " and t[3] == b"H -28.6         " and t[4] == b"WL  -0.1     0.0"
    assert t[5] == b"WR   0.0     0.0"
    n.odometry.y = -99.96  # 100.0 m would need 7 columns: whole metres
    n.odometry.x = 10.0
    p = refreshed(n)
    assert page_text(p)[2] == b"X 10.0M Y -100M "


def run_refresh(page, n):
    """The units of one whole refresh (the first must start it)."""
    units = [page.step(n)]
    while page._half >= 0:
        units.append(page.step(n))
    return units


def test_one_unit_per_step_and_only_the_changed_half_pages_are_sent():
    n = known("running")
    sent = []
    page = oled.StatusPage(D.SimDisplay(128, 8, D.QuietI2c()), sent.append, None, oled.PERIOD_MS, 500)
    units = [page.step(n) for _ in range(50)]
    # the first refresh sends every half page (the display's RAM is not known): a half line composed, drawn, sent
    assert units == [oled.LINE, oled.DRAW, oled.PAGE] * 16 + [oled.NOTHING] * 2 and sent == list(range(16))
    n.clock.advance_to(n.clock.now_us + 500000)
    n.link.heard_ms = n.clock.ticks_ms() - 20  # (the slave's age as it was)
    units = [page.step(n) for _ in range(20)]
    L, D_, P = oled.LINE, oled.DRAW, oled.PAGE
    # nothing changed: only the half whose turn it is to be sent anyway (refresh k sends half k % 16 whatever)
    assert units == [L] + [L, D_, P] + [L] * 14 + [oled.NOTHING] * 2 and sent == list(range(16)) + [1]
    n.clock.advance_to(n.clock.now_us + 500000)
    n.link.heard_ms = n.clock.ticks_ms() - 20
    n.link.speed[1] = -1.0  # row 5, right half (11)
    n.goal.i = 3  # row 3, right half (7)
    n.odometry.x = 1.5  # row 2, left half (4)
    units = [page.step(n) for _ in range(25)]
    assert units == [L] * 2 + [L, D_, P] + [L] + [L, D_, P] + [L] * 2 + [L, D_, P] + [L] * 3 + [L, D_, P] + [L] * 4 \
        + [oled.NOTHING]
    assert sent[16:] == [1, 2, 4, 7, 11] and page.refreshes == 3
    n.clock.advance_to(n.clock.now_us + 500000)
    n.link.heard_ms = n.clock.ticks_ms() - 20
    n.fault = 2  # row 1 (composed whole with its left half): "F SLAVE FAILSAFE", both halves changed
    run_refresh(page, n)
    n.clock.advance_to(n.clock.now_us + 500000)
    n.link.heard_ms = n.clock.ticks_ms() - 20
    n.fault = 3  # "F SLAVE ESTOP": only the right half differs
    run_refresh(page, n)
    assert sent[21:] == [2, 3, 3, 4] and page_text(page)[1] == b"F SLAVE ESTOP   "  # (3 and 4: their turns)


def test_a_line_unit_composes_at_most_8_cells_its_draw_unit_their_half_of_the_buffer_and_its_page_unit_sends_it():
    for state in ("running", "extremes", "fault"):
        n = known(state)
        bus = D.SimI2c()
        page = oled.build(D.SimDisplay, bus)
        drawn = []
        while not page.refreshes:
            text, ram, pixels = bytes(page.text), bytes(bus.ram), bytes(page.fb.buffer)
            h = page._half if page._half >= 0 else 0
            unit = page.step(n)
            changed = [i for i in range(1024) if bus.ram[i] != ram[i]]
            if unit == oled.PAGE:
                assert all(64 * h <= i < 64 * h + 64 for i in changed), (state, h)  # its 64 bytes of half page h
                continue
            assert not changed, (state, h)  # nothing reaches the panel but in a PAGE unit
            if unit == oled.DRAW:
                assert bytes(page.text) == text, (state, h)
                drawn_px = [i for i in range(128) if page.fb.buffer[i] != pixels[i]]
                assert all(64 * (h & 1) <= i < 64 * (h & 1) + 64 for i in drawn_px), (state, h)  # its half of fb
                continue
            assert unit == oled.LINE and bytes(page.fb.buffer) == pixels, (state, h)  # composed, not drawn
            cells = [i for i in range(128) if page.text[i] != text[i]]
            assert all(8 * h <= i < 8 * h + 8 for i in cells), (state, h, cells)  # half line h: cells 8h .. 8h + 7
            drawn.append(len(cells))
        assert len(drawn) == 16 and max(drawn) <= 8 and sum(drawn) > 16, (state, drawn)


def test_the_refresh_starts_every_period_and_a_late_one_starts_again_from_now():
    n = Node(SimClock(0))
    page = oled.StatusPage(D.SimDisplay(128, 8, D.QuietI2c()), lambda h: None, None, 500, oled.MOVING_PERIOD_MS)

    def refresh_at(ms):
        n.clock.advance_to(ms * 1000)
        return run_refresh(page, n)[0]

    assert refresh_at(0) == oled.LINE  # at once
    assert refresh_at(499) == oled.NOTHING
    assert refresh_at(500) == oled.LINE
    assert refresh_at(999) == oled.NOTHING and refresh_at(1000) == oled.LINE
    assert refresh_at(1700) == oled.LINE  # late, by less than a period: the next one keeps the phase
    assert refresh_at(1999) == oled.NOTHING and refresh_at(2000) == oled.LINE
    assert refresh_at(3200) == oled.LINE  # late by more than a period: the next one 500 ms from now
    assert refresh_at(3500) == oled.NOTHING and refresh_at(3699) == oled.NOTHING and refresh_at(3700) == oled.LINE
    assert page.refreshes == 7


def test_while_the_robot_drives_the_refresh_comes_every_moving_period():
    n = Node(SimClock(0))
    page = oled.StatusPage(D.SimDisplay(128, 8, D.QuietI2c()), lambda h: None, None, 500, 2000)
    assert (page.period_ms, page.moving_period_ms) == (500, 2000)
    built = oled.build(D.SimDisplay, D.QuietI2c())
    assert (built.period_ms, built.moving_period_ms) == (oled.PERIOD_MS, oled.MOVING_PERIOD_MS) == (500, 2000)

    def refresh_at(ms):
        n.clock.advance_to(ms * 1000)
        return run_refresh(page, n)[0]

    n.mode = 3  # RUNNING
    assert refresh_at(0) == oled.LINE
    assert refresh_at(500) == oled.NOTHING and refresh_at(1999) == oled.NOTHING
    assert refresh_at(2000) == oled.LINE
    assert refresh_at(3999) == oled.NOTHING and refresh_at(4000) == oled.LINE and page.refreshes == 3
    n.mode = 2  # ARMED: the goal done, the short period again, counted from the last refresh's start
    assert refresh_at(4499) == oled.NOTHING and refresh_at(4500) == oled.LINE and page.refreshes == 4
    assert refresh_at(5000) == oled.LINE
    n.mode = 3  # driving again: 2000 ms after the last start
    assert refresh_at(5500) == oled.NOTHING and refresh_at(6999) == oled.NOTHING and refresh_at(7000) == oled.LINE
    n.mode = 1
    assert refresh_at(7600) == oled.LINE  # stopped 600 ms after the last start: at once, in phase (7500)
    assert refresh_at(7999) == oled.NOTHING and refresh_at(8000) == oled.LINE and page.refreshes == 8
    # over 8 s of 20 ms passes with a unit each, the display starts a quarter of the refreshes while it drives
    starts = {}
    for mode in (1, 3):
        n.mode = mode
        starts[mode] = []
        t0 = n.clock.ticks_ms() + 8000  # (a whole period after the last start: from then on)
        for ms in range(t0, t0 + 8000, 20):
            n.clock.advance_to(ms * 1000)
            idle = page._half < 0
            if page.step(n) != oled.NOTHING and idle:
                starts[mode].append(ms - t0)
    assert starts[1] == list(range(0, 8000, 500)) and starts[3] == [0, 2000, 4000, 6000]


def test_the_pixels_are_those_text_draws_and_the_display_gets_them():
    import framebuf

    for state in ("running", "extremes", "fault"):
        bus = D.SimI2c()
        page = refreshed(known(state), bus)
        ref = bytearray(1024)
        f = framebuf.FrameBuffer(ref, 128, 64, framebuf.MONO_VLSB)
        for row, line in enumerate(page_text(page)):
            f.text(line, 0, 8 * row, 1)
        assert bytes(bus.ram) == bytes(ref), state  # the panel: every half page arrived where it belongs
        assert bus.picture() == bytes(ref), state  # and it lights all 64 rows


def test_the_driver_is_one_page_high_and_the_panel_is_set_for_64_rows():
    bus = D.SimI2c()
    page = oled.build(D.SimDisplay, bus)
    assert len(page.fb.buffer) == 128 and (page.fb.width, page.fb.height) == (128, 8)
    assert bus.settings[0xA8] == 63 and bus.settings[0xDA] == 0x12  # SET_MUX_RATIO, SET_COM_PIN_CFG of a 128 x 64
    unset = D.SimI2c()
    D.SimDisplay(128, 8, unset)  # the driver alone: the 8 rows it was told, one text row lit
    assert unset.settings[0xA8] == 7 and unset.settings[0xDA] == 0x02


def test_a_half_page_is_two_writes_of_7_and_65_bytes_to_its_place():
    bus = D.SimI2c()
    page = oled.build(D.SimDisplay, bus)
    buf = page.fb.buffer
    for i in range(128):
        buf[i] = 1 + i  # (no zero)
    w, b = bus.writes, bus.bytes
    page.show_half(11)  # page 5, columns 64..127: the buffer's right half
    assert (bus.writes - w, bus.bytes - b) == (2, 7 + 65)
    want = bytearray(1024)
    want[704:768] = buf[64:128]
    assert bus.ram == want
    page.show_half(4)  # page 2, columns 0..63: right after a right half (the pointer moved on to page 6)
    want[256:320] = buf[0:64]
    assert bus.ram == want
    for h in range(16):
        page.show_half(h)
    assert bytes(bus.ram) == bytes(buf) * 8


def test_no_display_no_page():
    assert oled.build(D.SimDisplay, D.SimI2c(present=False)) is None
    assert oled.build(D.SimDisplay, D.SimI2c(addr=0x3D)) is None  # a display at the other address does not answer


def test_a_changed_goal_is_named_again():
    n = Node()
    n.mode = 3
    n.goal = G.Goal("point", [0])
    page = refreshed(n)
    assert page_text(page)[0] == b"RUNNING POINT   "
    n.goal = G.Goal("lemniscate", [0, 1])
    n.clock.advance_to(n.clock.now_us + 2000000)  # (RUNNING: the moving period)
    page.step(n)
    page.step(n)  # (the kind is the right half: the second unit)
    assert page_text(page)[0] == b"RUNNING LEMNISC "
    n.host = Host()
    assert Host().clients == 0


def test_a_display_that_stops_answering_costs_the_page_not_the_robot():
    n = known("running")
    bus = D.SimI2c()
    page = oled.build(D.SimDisplay, bus)
    bus.present = False  # a loose wire: every transfer raises OSError(ENODEV), as SoftI2C does
    for _ in range(60):
        page.step(n)  # never raises
    assert page.errors > 0 and page._dirty == 0xFFFF  # every half again once it answers
    bus.present = True
    n.clock.advance_to(n.clock.now_us + 2000000)
    for _ in range(60):
        page.step(n)
    assert bytes(bus.ram) != bytes(1024) and page.errors > 0


def test_a_half_page_the_display_stops_acknowledging_is_an_error_and_sent_again():
    n = known("running")
    bus = D.SimI2c()
    page = oled.build(D.SimDisplay, bus)
    bus.nack_after = 30  # SoftI2C returns the ACKs it got: the first transfer comes up short
    units = []
    while page.errors == 0 and len(units) < 10:
        units.append(page.step(n))
    assert page.errors == 1 and units[-1] == oled.PAGE and page._dirty == 0xFFFF
    bus.nack_after = None
    while page._half >= 0:
        page.step(n)
    n.clock.advance_to(n.clock.now_us + 2000000)
    page.step(n)
    while page._half >= 0:
        page.step(n)
    import framebuf

    ref = bytearray(1024)
    f = framebuf.FrameBuffer(ref, 128, 64, framebuf.MONO_VLSB)
    for row, line in enumerate(page_text(page)):
        f.text(line, 0, 8 * row, 1)
    assert bytes(bus.ram) == bytes(ref)  # the next refresh put the whole page right


def test_no_page_when_the_panel_does_not_take_its_64_row_setting():
    probe = D.SimI2c()
    D.SimDisplay(128, 8, probe)  # what the driver's initialisation sends
    bus = D.SimI2c()
    bus.nack_after = probe.bytes + 2  # acknowledged; of the 5-byte command stream after it, 2 bytes only
    assert oled.build(D.SimDisplay, bus) is None


def test_a_panel_that_lost_power_is_set_up_again_and_shows_the_page():
    import framebuf

    n = known("running")
    bus = D.SimI2c()
    page = oled.build(D.SimDisplay, bus)
    for _ in range(50):
        page.step(n)
    bus.present = False  # its supply came loose: every transfer fails ...
    n.clock.advance_to(n.clock.now_us + 2000000)
    for _ in range(60):
        page.step(n)
    assert page.errors == 1 and page._half == -1  # one failure, and the rest of that refresh not tried
    bus.power_cycle()  # ... and came back: off, in page addressing, its RAM noise
    bus.present = True
    assert bus.picture() == bytes(1024)
    n.clock.advance_to(n.clock.now_us + 2000000)
    units = [page.step(n)]
    while page._half >= 0:
        units.append(page.step(n))
    assert units[0] == oled.INIT and units.count(oled.PAGE) == 16  # set up, then every half sent
    ref = bytearray(1024)
    f = framebuf.FrameBuffer(ref, 128, 64, framebuf.MONO_VLSB)
    for row, line in enumerate(page_text(page)):
        f.text(line, 0, 8 * row, 1)
    assert bus.on and bus.horizontal and bus.settings[0xA8] == 63 and bus.picture() == bytes(ref)
