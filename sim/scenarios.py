# The simulated experiments: setpoint profiles for the velocity loop, with what each one measures.
#
#   velocity-step: both wheels 0 -> target at t_step (default 45 rad/s, the dissertation's step; with the default
#                  plant and gains the PI output saturates on the way up, which is what the anti-windup is for).
#   windup:        setpoint 1.3x the velocity bound (unreachable) for 1 s, then 0.5x: windup recovery.
T_STEP_S = 0.1


class Scenario:
    def __init__(self, name, duration_s, setpoints, target, t_step, note):
        self.name = name
        self.duration_s = duration_s
        self.setpoints = setpoints  # f(t_s) -> (left, right), rad/s
        self.target = target  # the value the metrics measure against after t_step
        self.t_step = t_step
        self.note = note


def velocity_step(target=45.0, duration_s=1.5):
    def sp(t):
        v = target if t >= T_STEP_S else 0.0
        return (v, v)

    return Scenario("velocity-step", duration_s, sp, target, T_STEP_S, "0 -> %.3g rad/s at %.2g s" % (target, T_STEP_S))


def windup(omega_max=50.0, duration_s=2.5):
    high = 1.3 * omega_max
    low = 0.5 * omega_max
    switch = T_STEP_S + 1.0

    def sp(t):
        v = 0.0 if t < T_STEP_S else (high if t < switch else low)
        return (v, v)

    return Scenario("windup", duration_s, sp, low, switch, "%.3g rad/s for 1 s, then %.3g rad/s" % (high, low))


SCENARIOS = {"velocity-step": velocity_step, "windup": windup}
