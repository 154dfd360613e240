# Shared set-up for the firmware tests (CPython and the MicroPython unix port): a decoder on simulated pins.
from sim.hal import GpioPort, IdealEncoderDriver, SimPin
from slave.quadrature import QuadratureDecoder

BIT_A = 4
BIT_B = 5


def decoder(mode, state=0):
    port = GpioPort()
    pin_a = SimPin(port, BIT_A)
    pin_b = SimPin(port, BIT_B)
    drv = IdealEncoderDriver(port, pin_a, pin_b, state)
    dec = QuadratureDecoder(pin_a, pin_b, port.regs, 0, BIT_A, BIT_B, mode, False)
    return dec, drv
