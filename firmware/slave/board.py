# The slave board: pin map, PWM, encoder pins and clock from `machine`, injected into the logic (slave.app).
#
# Pin map (docs/pins.md): encoders L 4/5, R 12/14; L298N ENA 13, ENB 15 (board pull-down keeps it off through reset);
# direction IN1 L 0, R 2 (IN2 = NOT IN1 by an inverter); UART0 1/3 for the master link; GPIO16 maintenance jumper.
import time

import machine

from slave import app

PWM_L = 13
PWM_R = 15
DIR_L = 0
DIR_R = 2
ENC_L_A = 4
ENC_L_B = 5
ENC_R_A = 12
ENC_R_B = 14
MAINTENANCE = 16  # pulled up externally (10 k); a jumper to GND at power-up keeps the firmware from starting
GPIO_IN = 0x60000318  # GPIO0..15 input levels, one read gives both channels of both encoders
HARD_IRQ = False  # the ESP8266 port has no hard pin IRQs: every handler is scheduled
PWM_FREQ = 1000  # Hz; one frequency is shared by every channel, 1 kHz is the port's maximum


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


def run(overrides=None):
    hw = hardware()
    if maintenance_requested():
        return
    machine.freq(160000000)
    loop = app.build(hw, overrides)
    poll = loop.poll
    while True:
        poll()
