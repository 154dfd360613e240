# The running interpreter's float precision, for tolerances that hold in double (CPython, the 64-bit unix port) and
# on the ESP8266 (MICROPY_OBJ_REPR_C: single precision stored in 30 bits, the 2 low mantissa bits dropped).


def _eps():
    e = 1.0
    while 1.0 + 0.5 * e != 1.0:
        e *= 0.5
    return e


EPS = _eps()  # the spacing of floats at 1.0: 2**-52 (2.2e-16) in double, 2**-21 (4.8e-7) on the board
