# Stand-in for the ESP8266 port's `time` under the MicroPython unix port: ticks on a virtual clock that the test
# advances, so that nothing here ever sleeps (world.py says how the fakes fit together).
#
# As on the board, ticks wrap at 2**30 (MP_SMALL_INT_POSITIVE_MASK + 1), ticks_us and ticks_ms are separate
# counters (system_get_time() and a 64-bit microsecond count / 1000) and both start close to their wrap, so any
# subtraction of ticks shows. sleep_ms/sleep_us advance the clock (the board busy-waits). Allocation-free.
_PERIOD = 1 << 30
_MASK = _PERIOD - 1
_HALF = _PERIOD >> 1
US_START = _PERIOD - 3000000  # ticks_us wraps 3 s after power-up
MS_START = _PERIOD - 5000  # ticks_ms wraps 5 s after power-up

_now = 0  # us since power-up: the simulation's own time, unbounded
_limit = -1  # us: advancing past it raises SystemExit (a power cut that ends a test run); -1: none
_cost = 0  # us each clock read lets pass: a crude stand-in for the firmware's own time, in runs nobody steps
on_read = None  # called at every clock read: world.py serves pending pin interrupts there
on_sleep = None  # called with the us of every sleep: world.py logs it


def ticks_us():
    if on_read is not None:
        on_read()
    if _cost:
        advance(_cost)
    return (_now + US_START) & _MASK


def ticks_ms():
    if on_read is not None:
        on_read()
    if _cost:
        advance(_cost)
    return (_now // 1000 + MS_START) & _MASK


def ticks_diff(new, old):
    return ((new - old + _HALF) & _MASK) - _HALF


def ticks_add(ticks, delta):
    return (ticks + delta) & _MASK


def sleep_us(us):
    if on_sleep is not None:
        on_sleep(us)
    advance(us)


def sleep_ms(ms):
    if on_sleep is not None:
        on_sleep(ms * 1000)
    advance(ms * 1000)


# The test's side ------------------------------------------------------------------------------------------------

def now_us():
    return _now


def advance(us):
    """Let `us` microseconds pass (never backwards). Past the power-cut time, raise SystemExit: no firmware code
    catches it (the board's loop catches Exception and KeyboardInterrupt only), so it ends main.py as power would."""
    global _now
    if us < 0:
        raise ValueError("the virtual clock cannot go backwards")
    _now += us
    if 0 <= _limit < _now:
        raise SystemExit


def power_up(cut_at_us=-1, read_cost_us=0):
    """A fresh clock at 0 us; `cut_at_us`: when advance() ends the run (-1: never); `read_cost_us`: see _cost."""
    global _now, _limit, _cost
    _now = 0
    _limit = cut_at_us
    _cost = read_cost_us
