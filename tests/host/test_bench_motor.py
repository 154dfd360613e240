# ddr bench-motor and ddr sim bench-motor: one profile definition, arguments refused before the board is touched,
# a run through the slave's BENCH mode over a real pty (stepped: the profile's clock is the simulation's), the
# motors stopped at the end, after an error, a lost link and Ctrl-C, and the log read by sysid as is.

import pytest

from common import messages as M
from ddr import benchmotor, experiments, logger, sysid
from ddr.cli import main
from ddr.errors import DdrError

from test_logger import HEADER_ROW, FillsUp, data_rows, unplug


def test_the_profiles_are_the_ones_sysid_was_built_on():
    assert experiments.step().levels == (0, 450, 0, -450, 0, 800, 0, -800, 0)
    assert experiments.step().hold_s == 1.5
    st = experiments.staircase()
    assert st.levels[:3] == (0, 30, 60) and max(st.levels) == 1020 and min(st.levels) == -1020 and st.hold_s == 0.6
    assert experiments.PROFILES["staircase"]() == (st.levels, st.hold_s)  # the original interface
    p = experiments.prbs(amplitude=500, bit_s=0.05, duration_s=25.55)  # one whole period: 511 bits
    bits = p.levels[20:-20]
    assert len(bits) == 511 and set(bits) == {500, -500} and bits.count(500) == 256  # a maximum-length sequence
    assert p.levels[:20] == (0,) * 20 and p.levels[-20:] == (0,) * 20


@pytest.mark.parametrize("argv, words", [
    (["step", "--duties", "450,2000"], "--duties must be whole duties of 1 to 1023"),
    (["step", "--duties", "4x"], "--duties takes whole duties separated by commas"),
    (["step", "--hold", "0.001"], "--hold must be 0.02 to 60 s"),
    (["staircase", "--max-duty", "1100"], "--max-duty must be whole duties of 1 to 1023"),
    (["staircase", "--stair-step", "2000"], "--stair-step must be 1 to --max-duty"),
    (["staircase", "--stair-step", "1"], "would take 2449 s; at most 600 s"),
    (["prbs", "--duration", "900"], "--duration must be 2 bits"),
    (["prbs", "--hold", "1"], "--hold is not for the prbs profile"),
    (["step", "--amplitude", "300"], "--amplitude is not for the step profile"),
    (["step", "--refresh", "0.2"], "--refresh must be 0.02 s to half the ttl (0.15 s)"),
    (["step", "--ttl-ms", "500"], "--ttl-ms must be 1 to 300 ms"),
])
def test_arguments_are_refused_before_the_port_is_opened(tmp_path, capsys, argv, words):
    # the port does not exist: reaching it would be a different error
    assert main(["bench-motor"] + argv + ["--port", "/dev/nonexistent-port", "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "x.csv").exists()


def test_side_is_checked_by_the_parser(capsys):
    with pytest.raises(SystemExit):
        main(["bench-motor", "step", "--port", "/dev/null", "--side", "x", "--out", "-"])


def test_commands_are_renewed_inside_the_ttl_and_at_every_level_change():
    p = experiments.step(duties=(300,), hold_s=0.25)
    times = benchmotor.command_times(p, 0.1)
    assert times == pytest.approx([0.0, 0.1, 0.2, 0.25, 0.35, 0.45, 0.5, 0.6, 0.7, 0.75, 0.85, 0.95, 1.0, 1.1, 1.2,
                                   1.25])
    assert all(b - a <= 0.1 + 1e-9 for a, b in zip(times, times[1:]))


# over a real pty ----------------------------------------------------------------------------------------------------

@pytest.fixture
def robot(pty_slave):
    return pty_slave()


class StepPace:
    """The profile's clock is the simulated slave's: sleeping advances it (no wall clock in the test)."""

    def __init__(self, ep, at=None):
        self.ep = ep
        self.at = at  # (t_s, what) : what() runs once the profile reaches t_s
        self.t = 0.0

    def start(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep_until(self, t_s):
        if self.at and t_s >= self.at[0]:
            what, self.at = self.at[1], None
            what()
        if t_s > self.t and not getattr(self.ep, "unplugged", False):
            self.ep.advance(t_s - self.t)
        self.t = max(self.t, t_s)

    def settle(self):
        if not getattr(self.ep, "unplugged", False):
            self.ep.advance(0.05)


def stopped(ep):
    """The slave out of BENCH with both motors at duty 0."""
    ep.advance(0.05)
    node = ep.sim.node
    return node.mode in (M.DISARMED, M.FAILSAFE) and [w.motor.duty for w in node.loop.wheels] == [0, 0]


def test_a_step_through_bench_mode_logged_and_read_by_sysid(robot, tmp_path, capsys):
    ep, link, path = robot
    out = tmp_path / "step.csv"
    profile = experiments.step(duties=(400, 800), hold_s=0.4)
    assert benchmotor.run(link, path, profile, "l", str(out), pace=StepPace(ep), silence_s=60.0) == 0
    assert stopped(ep) and ep.sim.node.mode == M.DISARMED
    text = out.read_text()
    lines = text.splitlines()
    assert "# experiment: step: 0, then +u, 0, -u, 0 for u in 400,800 duty, 0.4 s each" in lines
    assert "# side: l (left motor only)" in lines
    assert "# commands: SET_MODE BENCH, SET_DUTY every 0.1 s and at each level change, ttl 300 ms" in lines
    assert HEADER_ROW in lines and lines[-1].startswith("# end: done, the motors were stopped: ")
    rows = data_rows(text)
    bench = [r for r in rows if r[9] == "BENCH"]
    assert len(bench) >= 0.9 * profile.duration_s / 0.02
    assert {int(r[5]) for r in bench} <= {0, 400, -400, 800, -800}
    assert {int(r[5]) for r in bench} >= {400, -400, 800, -800}  # every level reached the left motor
    assert all(int(r[6]) == 0 for r in rows)  # never the right one
    assert max(float(r[3]) for r in bench) > 30.0  # the wheel turned (800 duty: about 40 rad/s)
    assert rows[-1][9] == "DISARMED"
    assert all(r[11] == "0" for r in rows)  # a clean line: no gap
    rec = sysid.read_csv(str(out))  # as is
    assert rec.t.size == len(rows)
    assert capsys.readouterr().out.startswith("wrote %s: step experiment, %d rows" % (out, len(rows)))


def test_a_full_disk_mid_run_stops_the_motors(robot, monkeypatch):
    ep, link, path = robot
    disk = FillsUp(1 + 20)
    monkeypatch.setattr(logger, "open_output", lambda out: (disk, "disk.csv"))
    with pytest.raises(DdrError) as err:
        benchmotor.run(link, path, experiments.step(duties=(600,), hold_s=0.5), "both", "disk.csv",
                       pace=StepPace(ep), silence_s=60.0)
    assert str(err.value) == "cannot write disk.csv: No space left on device (20 rows kept), the motors were stopped"
    assert stopped(ep) and ep.sim.node.mode == M.DISARMED
    assert len(data_rows(disk.kept)) == 20 and disk.closed  # kept, and the file closed


def test_dev_full_refused_before_the_motors_move(robot):
    ep, link, path = robot
    with pytest.raises(DdrError, match=r"^cannot write /dev/full: No space left on device \(0 rows kept\), "
                                       r"nothing was sent to the motors$"):
        benchmotor.run(link, path, experiments.step(), "both", "/dev/full", pace=StepPace(ep), silence_s=60.0)
    assert ep.sim.node.mode == M.DISARMED


def test_ctrl_c_stops_the_motors_and_exits_130(robot, tmp_path, capsys):
    ep, link, path = robot
    out = tmp_path / "c.csv"

    def ctrl_c():
        raise KeyboardInterrupt

    rc = benchmotor.run(link, path, experiments.step(duties=(700,), hold_s=0.5), "r", str(out),
                        pace=StepPace(ep, at=(0.6, ctrl_c)), silence_s=60.0)
    assert rc == 130
    assert stopped(ep) and ep.sim.node.mode == M.DISARMED
    err = capsys.readouterr().err.strip()
    assert err.startswith("ddr: interrupted, the motors were stopped; ") and str(out) in err and "\n" not in err
    assert out.read_text().splitlines()[-1].startswith("# end: interrupted (Ctrl-C), the motors were stopped: ")


def test_a_lost_link_leaves_the_motors_stopped_by_the_slave(robot, tmp_path):
    ep, link, path = robot
    out = tmp_path / "lost.csv"
    with pytest.raises(DdrError) as err:
        benchmotor.run(link, path, experiments.step(duties=(700,), hold_s=0.5), "both", str(out),
                       pace=StepPace(ep, at=(0.6, lambda: unplug(ep))), silence_s=60.0)
    msg = str(err.value)
    assert "the link to the slave failed" in msg and "the stop was not acknowledged" in msg \
        and "the slave's watchdog stops the motors within 300 ms" in msg and "motors were stopped" not in msg
    assert "\n" not in msg
    assert out.read_text().splitlines()[-1].startswith("# end: failed: ")
    sim = ep.sim  # the endpoint is gone; the board runs on alone
    end = sim.t_us + 0.6e6
    while sim.t_us < end:
        sim.step()
    assert [w.motor.duty for w in sim.node.loop.wheels] == [0, 0] and sim.node.mode == M.FAILSAFE


def test_a_refused_bench_mode_is_one_line_and_leaves_the_slave_disarmed(robot, tmp_path):
    ep, link, path = robot
    link.request(M.ESTOP, (0,))
    with pytest.raises(DdrError, match=r"^SET_MODE refused: BAD_STATE, the motors were stopped; \d+ rows"):
        benchmotor.run(link, path, experiments.step(), "both", str(tmp_path / "e.csv"), pace=StepPace(ep),
                       silence_s=60.0)
    assert ep.sim.node.mode == M.ESTOPPED


# the simulated bench: the same profiles and writer -------------------------------------------------------------------

def test_sim_bench_motor_writes_the_same_csv_and_keeps_its_old_flag(tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert main(["sim", "bench-motor", "prbs", "--side", "r", "--duration", "2", "--csv", str(out)]) == 0
    text = out.read_text()
    assert text.splitlines()[text.splitlines().index(HEADER_ROW + ",omega_true_l,omega_true_r")]
    rows = data_rows(text.replace(",omega_true_l,omega_true_r", ""))
    assert len(rows) == 400  # 1 s rest, 2 s of bits, 1 s rest at 100 Hz
    assert {int(r[6]) for r in rows} == {0, 600, -600} and {int(r[5]) for r in rows} == {0}
    assert all(r[9:12] == ["BENCH", "none", "0"] for r in rows)
    assert "# experiment: prbs: 9-bit maximum-length sequence of +-600 duty, 0.1 s per bit, 2 s, with 1 s of rest " \
           "either side" in text
    assert sysid.read_csv(str(out)).t.size == 400
    assert main(["sim", "bench-motor", "step", "--out", str(tmp_path / "s.csv"), "--hold", "0.2"]) == 0
    assert "wrote %s: step experiment, 180 rows, 1.8 s, side both" % (tmp_path / "s.csv") in capsys.readouterr().out


def test_sim_bench_motor_to_stdout(capsys):
    assert main(["sim", "bench-motor", "step", "--duties", "500", "--hold", "0.1", "--out", "-"]) == 0
    cap = capsys.readouterr()
    assert len(data_rows(cap.out.replace(",omega_true_l,omega_true_r", ""))) == 50
    assert cap.err.startswith("wrote stdout: step experiment, 50 rows")


def test_sim_bench_motor_refuses_bad_arguments_before_running(tmp_path, capsys):
    assert main(["sim", "bench-motor", "step", "--duties", "0", "--out", str(tmp_path / "x.csv")]) == 2
    assert "--duties must be whole duties of 1 to 1023" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
