# Bench experiments: open-loop duty profiles for system identification, the same on the real robot and in the
# simulator (`ddr sim bench-motor` runs them on the simulated slave and writes the telemetry CSV).
#
#   step:      rest, then duty steps 0 -> +u1 -> 0 -> -u1 -> 0 -> +u2 -> 0 -> -u2 -> 0, 1.5 s each: time constants
#              and gain in both directions, at two amplitudes.
#   staircase: 0 up to +1020 and back through 0 down to -1020 in steps of 30 duty, 0.6 s each: the static curve,
#              so dead-zone and speed bound in both directions.
STEP_HOLD_S = 1.5
STEP_LEVELS = (0, 450, 0, -450, 0, 800, 0, -800, 0)
STAIR_HOLD_S = 0.6
STAIR_STEP = 30


def step_profile():
    levels = STEP_LEVELS
    return levels, STEP_HOLD_S


def staircase_profile():
    up = list(range(0, 1021, STAIR_STEP))
    levels = up + up[::-1][1:] + [-u for u in up[1:]] + [-u for u in up[::-1][1:]]
    return tuple(levels), STAIR_HOLD_S


PROFILES = {"step": step_profile, "staircase": staircase_profile}


def duty_at(levels, hold_s, t_s):
    k = int(t_s / hold_s)
    return levels[k] if k < len(levels) else 0


def duration(levels, hold_s):
    return len(levels) * hold_s
