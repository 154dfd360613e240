# Bench experiments: open-loop duty profiles for system identification, one definition for the real robot
# (`ddr bench-motor`, through the slave's BENCH mode) and the simulator (`ddr sim bench-motor`).
#
#   step:      rest, then duty steps 0 -> +u1 -> 0 -> -u1 -> 0 -> +u2 -> 0 -> -u2 -> 0, 1.5 s each: time constants
#              and gain in both directions, at two amplitudes.
#   staircase: 0 up to +1020 and back through 0 down to -1020 in steps of 30 duty, 0.6 s each: the static curve,
#              so dead-zone and speed bound in both directions.
#   prbs:      a maximum-length pseudo-random binary sequence (9-bit LFSR, x^9 + x^5 + 1) between +a and -a duty,
#              one bit per 0.1 s, between two rests: a broadband input for cross-validating a model.
# A profile is a list of duty levels, each held the same time; it is checked when built, so a bad argument is
# refused before any motor turns.
from ddr.errors import DdrError

STEP_HOLD_S = 1.5
STEP_LEVELS = (0, 450, 0, -450, 0, 800, 0, -800, 0)
STEP_DUTIES = (450, 800)
STAIR_HOLD_S = 0.6
STAIR_STEP = 30
STAIR_MAX = 1020
PRBS_AMPLITUDE = 600
PRBS_BIT_S = 0.1
PRBS_DURATION_S = 20.0
PRBS_REST_S = 1.0
DUTY_MAX = 1023  # what SET_DUTY carries
HOLD_MIN_S = 0.02  # a level shorter than one telemetry period (20 ms) never shows in the log
HOLD_MAX_S = 60.0
DURATION_MAX_S = 600.0  # one experiment at most 10 minutes


class Profile:
    """Duty levels (-1023..1023), each held hold_s seconds; the same on both sides the experiment drives."""

    def __init__(self, name, levels, hold_s, summary):
        self.name = name
        self.levels = tuple(levels)
        self.hold_s = hold_s
        self.summary = summary  # one line for the log's header

    @property
    def duration_s(self):
        return duration(self.levels, self.hold_s)

    def duty_at(self, t_s):
        return duty_at(self.levels, self.hold_s, t_s)


def _check_duty(flag, u, low=1):
    if not isinstance(u, int) or not low <= abs(u) <= DUTY_MAX:
        raise DdrError("%s must be whole duties of %d to %d in magnitude, not %r" % (flag, low, DUTY_MAX, u))


def _check_hold(flag, s):
    if not HOLD_MIN_S <= s <= HOLD_MAX_S:  # (NaN fails this too)
        raise DdrError("%s must be %g to %g s, not %r" % (flag, HOLD_MIN_S, HOLD_MAX_S, s))


def step(duties=STEP_DUTIES, hold_s=STEP_HOLD_S):
    if not duties:
        raise DdrError("--duties needs at least one step amplitude")
    for u in duties:
        _check_duty("--duties", u)
    _check_hold("--hold", hold_s)
    levels = [0]
    for u in duties:
        levels += [u, 0, -u, 0]
    return _checked(Profile("step", levels, hold_s, "step: 0, then +u, 0, -u, 0 for u in %s duty, %g s each" % (
        ",".join(str(u) for u in duties), hold_s)))


def staircase(max_duty=STAIR_MAX, stair_step=STAIR_STEP, hold_s=STAIR_HOLD_S):
    _check_duty("--max-duty", max_duty)
    if not isinstance(stair_step, int) or not 1 <= stair_step <= max_duty:
        raise DdrError("--stair-step must be 1 to --max-duty (%d) duty, not %r" % (max_duty, stair_step))
    _check_hold("--hold", hold_s)
    up = list(range(0, max_duty + 1, stair_step))
    levels = up + up[::-1][1:] + [-u for u in up[1:]] + [-u for u in up[::-1][1:]]
    return _checked(Profile("staircase", levels, hold_s, "staircase: 0 to +%d to 0 to -%d to 0 in steps of %d duty, "
                            "%g s each" % (up[-1], up[-1], stair_step, hold_s)))


def prbs(amplitude=PRBS_AMPLITUDE, bit_s=PRBS_BIT_S, duration_s=PRBS_DURATION_S):
    _check_duty("--amplitude", amplitude)
    _check_hold("--bit", bit_s)
    if not 2 * bit_s <= duration_s <= DURATION_MAX_S:
        raise DdrError("--duration must be 2 bits (%g s) to %g s, not %r" % (2 * bit_s, DURATION_MAX_S, duration_s))
    rest = max(1, int(round(PRBS_REST_S / bit_s)))
    bits = []
    state = 0x1FF
    for _ in range(int(round(duration_s / bit_s))):
        bits.append(amplitude if state & 1 else -amplitude)
        state = (state >> 1) | (((state ^ (state >> 4)) & 1) << 8)  # taps 9 and 5: period 511
    levels = [0] * rest + bits + [0] * rest
    return _checked(Profile("prbs", levels, bit_s, "prbs: 9-bit maximum-length sequence of +-%d duty, %g s per bit, "
                            "%g s, with %g s of rest either side" % (amplitude, bit_s, duration_s, rest * bit_s)))


def _checked(profile):
    if profile.duration_s > DURATION_MAX_S:
        raise DdrError("the %s profile would take %.0f s; at most %g s a run (fewer levels or shorter holds)" % (
            profile.name, profile.duration_s, DURATION_MAX_S))
    return profile


BUILDERS = {"step": step, "staircase": staircase, "prbs": prbs}


def build(name, **params):
    """The named profile with the given parameters (None means the default); DdrError on a bad one."""
    return BUILDERS[name](**{k: v for k, v in params.items() if v is not None})


# the original interface: (levels, hold) per profile at its defaults
def step_profile():
    return STEP_LEVELS, STEP_HOLD_S


def staircase_profile():
    p = staircase()
    return p.levels, p.hold_s


PROFILES = {"step": step_profile, "staircase": staircase_profile}


def duty_at(levels, hold_s, t_s):
    k = int(t_s / hold_s)
    return levels[k] if k < len(levels) else 0


def duration(levels, hold_s):
    return len(levels) * hold_s


# which flag belongs to which profile (the CLI's names): a flag given for another profile is refused
FLAGS = {"duties": ("step", "--duties"), "hold": (("step", "staircase"), "--hold"),
         "max_duty": ("staircase", "--max-duty"), "stair_step": ("staircase", "--stair-step"),
         "amplitude": ("prbs", "--amplitude"), "bit": ("prbs", "--bit"), "duration": ("prbs", "--duration")}


def parse_duties(text):
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise DdrError("--duties takes whole duties separated by commas, e.g. 450,800, not %r" % text) from None


def from_args(args):
    """The profile `args.experiment` with its flags (None: the default), every flag checked before any work."""
    name = args.experiment
    for attr, (owners, flag) in FLAGS.items():
        if getattr(args, attr, None) is not None and name not in (owners if isinstance(owners, tuple) else (owners,)):
            raise DdrError("%s is not for the %s profile" % (flag, name))
    if name == "step":
        duties = parse_duties(args.duties) if args.duties is not None else None
        return build("step", duties=duties, hold_s=args.hold)
    if name == "staircase":
        return build("staircase", max_duty=args.max_duty, stair_step=args.stair_step, hold_s=args.hold)
    return build("prbs", amplitude=args.amplitude, bit_s=args.bit, duration_s=args.duration)
