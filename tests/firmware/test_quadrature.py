# Quadrature decoder against exact edge sequences, every mode, both directions, reversals, impossible transitions.
from rig import decoder
from slave.quadrature import X1, X2, X4, QuadratureDecoder
from sim.hal import GpioPort, SimPin


def test_x4_counts_every_edge_both_ways():
    dec, drv = decoder(X4)
    drv.steps(1560)
    assert dec.count == 1560
    drv.steps(-2000)
    assert dec.count == -440
    assert dec.missed == 0


def test_x2_counts_a_edges_both_ways():
    dec, drv = decoder(X2)
    drv.steps(780 * 2)
    assert dec.count == 780
    drv.steps(-780 * 2)
    assert dec.count == 0
    assert dec.missed == 0


def test_x1_counts_one_per_cycle_both_ways():
    dec, drv = decoder(X1)
    drv.steps(4 * 390)
    assert dec.count == 390
    drv.steps(-4 * 390)
    assert dec.count == 0
    assert dec.missed == 0


def test_reversal_at_every_phase_returns_to_zero():
    for mode in (X4, X2):
        for start in range(4):
            dec, drv = decoder(mode)
            drv.steps(start)
            base = dec.count
            for k in range(1, 9):
                drv.steps(k)
                drv.steps(-k)
            assert dec.count == base, (mode, start)


def test_x1_round_trip_is_within_one_count():
    # x1 counts forward at one A-rise position and backward at the other: +-1 count of hysteresis, no more
    for start in range(4):
        for k in range(1, 13):
            dec, drv = decoder(X1)
            drv.steps(start)
            base = dec.count
            drv.steps(k)
            drv.steps(-k)
            assert -1 <= dec.count - base <= 1, (start, k)


def test_x1_dither_on_the_rising_edge_drifts():
    # The price of a rising-edge-only IRQ (docs/encoders.md): dithering across the A-rise position counts every
    # forward crossing and no backward one. The velocity loop holds a stopped wheel inside the dead-zone.
    dec, drv = decoder(X1)
    for _ in range(5):
        drv.steps(1)
        drv.steps(-1)
    assert dec.count == 5


def test_x4_reversal_mid_cycle_is_exact():
    dec, drv = decoder(X4)
    drv.steps(3)
    drv.steps(-5)
    drv.steps(1)
    assert dec.count == -1


def test_x1_counts_only_the_rising_a_position():
    dec, drv = decoder(X1)
    drv.steps(1)  # 0 -> 2: A rises with B low: forward
    assert dec.count == 1
    drv.steps(3)  # through B rise, A fall, B fall: no count
    assert dec.count == 1
    drv.steps(-2)  # back through B rise (1 -> 3, A rises with B high): backward
    assert dec.count == 0


def test_impossible_transition_is_counted_not_guessed():
    dec, drv = decoder(X4)
    drv.goto(3)  # 0 -> 3 skips a state: both channels changed
    assert dec.missed >= 1
    assert dec.count == 0


def test_x2_repeated_level_counts_as_missed():
    dec, drv = decoder(X2)
    pin_a = drv.pins[0]
    pin_a.handler(pin_a)  # a callback with A unchanged: an edge pair was lost or read late
    assert dec.missed == 1
    assert dec.count == 0


def test_hint_counts_each_callback_in_the_direction_of_travel():
    for mode in (X4, X2, X1):
        dec, drv = decoder(mode)
        dec.hint = 1
        drv.steps(40)
        assert dec.count == 40 * mode // 4, mode
        dec.hint = -1
        drv.steps(40)  # told it turns backwards: the channels are not read
        assert dec.count == 0, mode
        dec.hint = 0
        drv.steps(-40)
        assert dec.count == -40 * mode // 4, mode


def test_irq_registration_matches_the_mode():
    port = GpioPort()
    for mode, a_trig, b_trig in ((X4, 3, 3), (X2, 3, 0), (X1, 1, 0)):
        pa = SimPin(port, 4)
        pb = SimPin(port, 5)
        QuadratureDecoder(pa, pb, port.regs, 0, 4, 5, mode, False)
        assert pa.trigger == a_trig and pb.trigger == b_trig, mode
        assert pa.handler is not None
        assert (pb.handler is not None) == (mode == X4)


def test_bad_mode_raises():
    port = GpioPort()
    try:
        QuadratureDecoder(SimPin(port, 4), SimPin(port, 5), port.regs, 0, 4, 5, 3, False)
    except ValueError:
        return
    raise AssertionError("mode 3 accepted")


def test_hard_irq_is_refused_like_the_esp8266():
    port = GpioPort()
    try:
        QuadratureDecoder(SimPin(port, 4), SimPin(port, 5), port.regs, 0, 4, 5, X1, True)
    except ValueError:
        return
    raise AssertionError("hard=True accepted")
