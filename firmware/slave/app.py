# Builds the slave's velocity loop from injected hardware: the one place where the pieces are wired together.
#
# `hw` is a dict: clock (ticks_us/ticks_diff/ticks_add), port + addr (GPIO input register), enc_l / enc_r as
# (pin_a, pin_b, bit_a, bit_b), pwm_l / pwm_r, dir_l / dir_r, and hard (False on the ESP8266). The board module
# builds it from `machine`; the simulator builds it from its fakes.
from slave import config as config_mod
from slave.control import VelocityLoop, Wheel
from slave.motor import Motor
from slave.pi import PI, awc_from_name
from slave.quadrature import QuadratureDecoder
from slave.speed import MovingAverage, TrackingLoop


def build(hw, overrides):
    cfg = config_mod.merged(overrides)
    # Motors first: both are off before an encoder or timer exists.
    motor_l = Motor(hw["pwm_l"], hw["dir_l"], None, cfg["deadzone_comp"], False)
    motor_r = Motor(hw["pwm_r"], hw["dir_r"], None, cfg["deadzone_comp"], False)
    limit = float(cfg["duty_limit"])  # both wheels' PIs share their limits and mode
    awc = awc_from_name(cfg["awc"])
    wheels = []
    for side, motor in (("l", motor_l), ("r", motor_r)):
        pin_a, pin_b, bit_a, bit_b = hw["enc_" + side]
        decoder = QuadratureDecoder(pin_a, pin_b, hw["port"], hw["addr"], bit_a, bit_b, cfg["decode"], hw["hard"])
        cpr = decoder.counts_per_rev  # merged() has refused every estimator name but ma and pll
        estimator = (TrackingLoop(cpr, cfg["pll_bandwidth"]) if cfg["estimator"] == "pll"
                     else MovingAverage(cpr, cfg["ma_window"]))
        g = cfg["gains_" + side]
        pi = PI(g["kp"], g["ki"], awc, g["awc_gain"], -limit, limit)
        wheels.append(Wheel(decoder, estimator, pi, motor, cfg["sign_" + side], cfg["hint_on_rad_s"],
                            cfg["hint_off_rad_s"], cfg["direction_hint"]))
    loop = VelocityLoop(hw["clock"], wheels, 1000000 // cfg["loop_hz"])
    return loop
