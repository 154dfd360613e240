# The slave board: the boot order, the REPL escape, and `machine`'s PWM, pins, UART and clock injected into the logic.
#
# Boot (docs/pins.md, "Boot and the REPL escape"): main.py turns Ctrl-C off, run() sets both motor enables to duty
# 0, reads the GPIO16 jumper once and, unless it is fitted, takes UART0 from the REPL before anything slow. Only the
# jumper leads to the REPL; nothing the master sends can (its traffic carries 0x03 bytes, Ctrl-C).
# This module's top level has no branch, and must keep none: a Ctrl-C that arrived just before main.py turned it off
# is raised at the first branch the VM takes, and that must lie inside run()'s try.
import gc
import os
import time

import machine
import micropython

from micropython import const

from slave.pins import DIR_L, DIR_R, ENC_L_A, ENC_L_B, ENC_R_A, ENC_R_B, HARD_IRQ, MAINTENANCE, PWM_L, PWM_R

# _GPIO_IN: bits 0..15 the level of every pad (outputs and PWM too: mask what you read), 16..18 the boot straps. One
# read gives both channels of both encoders. The address is a long int on the board; the values read are small.
_GPIO_IN = const(0x60000318)
_PWM_FREQ = const(1000)  # Hz at power-up (then the `pwm_freq` setting); one frequency for every channel, 1 kHz at most
_UART_BAUD = const(115200)
_UART_RXBUF = const(256)  # bytes of UART0 ring buffer: 22 ms of the line (the port's default of 16 holds 1.3 ms)
_CPU_HZ = const(160000000)  # the port runs at 80 MHz until told (80 or 160 only)
_RETRY_MS = const(1000)  # after a failed start, with the motors off, the node is built again


def motors_off():
    """Both enables at duty 0 and both direction pins low: the first thing the board does. (The stubs lack the
    esp8266 port's `duty=` keyword, which machine_pwm.c accepts: a false positive, hence the ignores.)"""
    pin = machine.Pin
    return {
        "pwm_l": machine.PWM(pin(PWM_L, pin.OUT, value=0), freq=_PWM_FREQ, duty=0),  # type: ignore[call-arg]
        "pwm_r": machine.PWM(pin(PWM_R, pin.OUT, value=0), freq=_PWM_FREQ, duty=0),  # type: ignore[call-arg]
        "dir_l": pin(DIR_L, pin.OUT, value=0),
        "dir_r": pin(DIR_R, pin.OUT, value=0),
    }


def maintenance_requested():
    """The REPL escape: the GPIO16 jumper to GND, read once at power-up, with no window and no delay. GPIO16 has
    neither a pull nor an IRQ of its own: the board carries a 10 k pull-up."""
    return machine.Pin(MAINTENANCE, machine.Pin.IN).value() == 0


def take_uart():
    """UART0 from the REPL (dupterm slot 1) for the master link, and the CPU at 160 MHz."""
    os.dupterm(None, 1)
    machine.freq(_CPU_HZ)
    return machine.UART(0, _UART_BAUD, rxbuf=_UART_RXBUF, timeout=0)  # timeout 0: readinto returns None at once


def hardware(outputs):
    """The hardware dict slave.app.build takes, around the outputs motors_off() made."""
    pin = machine.Pin
    hw = dict(outputs)
    hw["clock"] = time
    hw["port"] = machine.mem32
    hw["addr"] = _GPIO_IN  # a long int on the board (above 2**30): made once, here; reads return small ints
    hw["enc_l"] = (pin(ENC_L_A, pin.IN), pin(ENC_L_B, pin.IN), ENC_L_A, ENC_L_B)
    hw["enc_r"] = (pin(ENC_R_A, pin.IN), pin(ENC_R_B, pin.IN), ENC_R_A, ENC_R_B)
    hw["hard"] = HARD_IRQ
    return hw


def start(uart, outputs):
    """The node on this board's hardware. Its modules are imported here, after the REPL has let go of UART0:
    importing them is the slow part of the boot."""
    from slave import app, config
    from slave.node import SlaveNode
    from slave.store import Store

    hw = hardware(outputs)
    pwm = hw["pwm_l"]

    def build(overrides):
        loop = app.build(hw, overrides)  # raises on a bad configuration, before the frequency changes
        pwm.freq(config.merged(overrides)["pwm_freq"])  # one frequency, shared by both channels
        return loop

    return SlaveNode(uart, time, build, Store(os, "slave.json"))


def serve(node, passes):
    """The main loop: node.poll() as often as the CPU allows, forever (passes None) or `passes` times (tests)."""
    if passes is None:
        while True:
            node.poll()
    while passes > 0:
        node.poll()
        passes -= 1


def halt(outputs):
    outputs["pwm_l"].duty(0)
    outputs["pwm_r"].duty(0)


def run():
    """The slave from power-up. Returns only when the jumper is fitted (main.py then ends at the REPL). Otherwise it
    neither returns nor raises, since either would stop the main loop with the PWM running and leave an interpreter
    behind: any failure (a node that cannot be built, a stray KeyboardInterrupt) stops the motors and builds the node
    again after _RETRY_MS. Only SystemExit passes, which nothing in the firmware raises."""
    outputs = motors_off()  # first: no branch before it, so not even a pending Ctrl-C comes sooner
    uart = None
    while True:
        try:
            if uart is None:
                if maintenance_requested():
                    micropython.kbd_intr(3)  # the REPL's Ctrl-C back (main.py turned it off)
                    return
                uart = take_uart()
            node = start(uart, outputs)
            # Collections only when an allocation fails: a function whose frame needs more than 11 words takes it
            # from the heap and gives it back at once, every call (py/objfun.c), and the stock _boot.py's threshold
            # (a quarter of the heap) would turn that churn into a ~1 ms GC pause every few hundred passes, each
            # costing encoder counts at speed.
            gc.collect()
            gc.threshold(-1)
            serve(node, None)
        except (Exception, KeyboardInterrupt):
            halt(outputs)
            time.sleep_ms(_RETRY_MS)
