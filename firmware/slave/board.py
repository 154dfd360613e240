# The slave board: PWM, encoder pins and clock from `machine` on the pin map of slave.pins, injected into the logic.
import os
import time

import machine

from slave import app
from slave.node import SlaveNode
from slave.store import Store
from slave.pins import (DIR_L, DIR_R, ENC_L_A, ENC_L_B, ENC_R_A, ENC_R_B, GPIO_IN, HARD_IRQ, MAINTENANCE, PWM_FREQ,
                        PWM_L, PWM_R)

def hardware():
    # Enables first and at duty 0, so a motor cannot twitch while the rest comes up. (The stubs lack the esp8266
    # port's `duty=` keyword, which machine_pwm.c accepts: a false positive, hence the ignores.)
    pwm_l = machine.PWM(machine.Pin(PWM_L, machine.Pin.OUT, value=0), freq=PWM_FREQ, duty=0)  # type: ignore[call-arg]
    pwm_r = machine.PWM(machine.Pin(PWM_R, machine.Pin.OUT, value=0), freq=PWM_FREQ, duty=0)  # type: ignore[call-arg]
    pin = machine.Pin
    return {
        "clock": time,
        "port": machine.mem32,
        "addr": GPIO_IN,
        "enc_l": (pin(ENC_L_A, pin.IN), pin(ENC_L_B, pin.IN), ENC_L_A, ENC_L_B),
        "enc_r": (pin(ENC_R_A, pin.IN), pin(ENC_R_B, pin.IN), ENC_R_A, ENC_R_B),
        "pwm_l": pwm_l,
        "pwm_r": pwm_r,
        "dir_l": pin(DIR_L, pin.OUT, value=0),
        "dir_r": pin(DIR_R, pin.OUT, value=0),
        "hard": HARD_IRQ,
    }


def maintenance_requested(window_ms=3000):
    """The REPL escape: the GPIO16 jumper, or Ctrl-C during a window at power-up (the REPL is still attached)."""
    jumper = machine.Pin(MAINTENANCE, machine.Pin.IN)
    if jumper.value() == 0:
        return True
    time.sleep_ms(window_ms)  # Ctrl-C here raises KeyboardInterrupt and leaves the user at the prompt
    return jumper.value() == 0


def run():
    hw = hardware()
    if maintenance_requested():
        return
    machine.freq(160000000)
    # UART0 carries the master link from here on: detach the REPL (after the escape window, never in boot.py)
    uart = machine.UART(0, 115200, rxbuf=256, timeout=0)
    os.dupterm(None, 1)
    node = SlaveNode(uart, time, lambda overrides: app.build(hw, overrides), Store(os))
    poll = node.poll
    while True:
        poll()
