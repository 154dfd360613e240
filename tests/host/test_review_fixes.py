# The review's findings: each defect as the reviewer met it, refused in one line or fixed.
import json

import pytest

from ddr.cli import main
from test_rough_edges import one_line_error


def usage_error(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    for w in words if isinstance(words, tuple) else (words,):
        assert w in err, err
    return err


@pytest.mark.parametrize("command", ["console", "monitor"])
@pytest.mark.parametrize("baud", ["2147483648", "49", "0"])
def test_baud_outside_the_serial_range_is_refused_by_the_parser(capsys, command, baud):
    usage_error(capsys, [command, "--port", "/dev/null", "--baud", baud], ("--baud", "50 to 4000000"))


SLOW = {"order": 1, "K": 0.011, "tau_s": 0.1, "deadzone_duty": 82.0, "omega_max_rad_s": 10.0, "fit_percent": 99}




@pytest.fixture
def slow_model(tmp_path):
    path = tmp_path / "slow.json"
    path.write_text(json.dumps({"l": SLOW, "r": SLOW}))
    return str(path)


def test_the_default_step_target_is_checked_against_a_slow_model(capsys, slow_model):
    one_line_error(capsys, ["sim", "run", "velocity-step", "--model", slow_model],
                   ("default target, 45 rad/s", "bound of 10 rad/s", "--target"))


@pytest.mark.parametrize("target", ["0.001", "-0.5"])
def test_a_step_target_below_1_rad_s_is_refused(capsys, target):
    one_line_error(capsys, ["sim", "run", "velocity-step", "--target", target], "1 <= |target| <= 50 rad/s")


def test_sysid_labels_each_fit_with_the_log_it_was_made_on(tmp_path, capsys):
    step_l, stair = str(tmp_path / "step_l.csv"), str(tmp_path / "stair.csv")
    assert main(["sim", "bench-motor", "step", "--side", "l", "--csv", step_l]) == 0
    assert main(["sim", "bench-motor", "staircase", "--csv", stair]) == 0
    capsys.readouterr()
    assert main(["sysid", step_l, stair]) == 0
    out = capsys.readouterr().out
    side_r = out[out.index("side r"):]
    assert "on " + step_l not in side_r and "on " + stair in side_r, out
    assert "on " + step_l in out[:out.index("side r")], out
    assert main(["sysid", step_l, stair, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["sides"]["r"]["fitted_on"] == [stair] and len(doc["sides"]["r"]["fit_percent"]) == 1
    assert doc["sides"]["l"]["fitted_on"] == [step_l, stair]


def test_an_output_on_an_input_or_another_output_is_refused_before_any_work(tmp_path, capsys, slow_model,
                                                                              monkeypatch):
    from ddr import simrun, sysid

    monkeypatch.setattr(simrun, "run", lambda *a, **k: pytest.fail("ran"))
    monkeypatch.setattr(sysid, "identify", lambda *a, **k: pytest.fail("ran"))
    log = tmp_path / "st.csv"
    log.write_text("t_s\n")
    model_text = open(slow_model).read()
    one_line_error(capsys, ["sysid", str(log), "--out", str(log)], ("--out", "this command reads"))
    one_line_error(capsys, ["sim", "run", "velocity-step", "--model", slow_model, "--target", "5", "--csv",
                            slow_model], ("--csv", "--model", "this command reads"))
    x = str(tmp_path / "x.png")
    one_line_error(capsys, ["sim", "run", "velocity-step", "--csv", x, "--plot", x], "the same file")
    one_line_error(capsys, ["sysid", str(log), "--out", x, "--plot", str(tmp_path / "." / "x.png")], "the same file")
    assert log.read_text() == "t_s\n" and open(slow_model).read() == model_text


def test_outputs_that_are_one_file_through_a_link_are_refused(tmp_path):
    from ddr import outputs
    from ddr.errors import DdrError

    real = tmp_path / "a.csv"
    real.write_text("")
    (tmp_path / "b.csv").symlink_to(real)
    with pytest.raises(DdrError, match="same file"):
        outputs.check([("--csv", str(real)), ("--out", str(tmp_path / "b.csv"))])
    outputs.check([("--csv", str(real)), ("--out", str(tmp_path / "c.csv"))], inputs=[("--model", None)])


@pytest.mark.parametrize("argv", [["sim", "run", "velocity-step", "--csv", "-"],
                                  ["sim", "run", "velocity-step", "--plot", "-"],
                                  ["tune", "m.json", "--out", "-"]])
def test_a_dash_output_is_refused_where_stdout_carries_the_table(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.json").write_text(json.dumps({"l": SLOW, "r": SLOW}))
    one_line_error(capsys, argv, ("-:", "stdout", "takes a file name"))
    assert not (tmp_path / "-").exists()


@pytest.mark.parametrize("argv, words", [
    (["--estimator", "pll", "--ma-window", "5"], ("--ma-window is for the ma estimator", "this run's is pll")),
    (["--pll-bandwidth", "60"], ("--pll-bandwidth is for the pll estimator", "ma (the firmware's default)")),
])
def test_an_estimator_flag_the_chosen_estimator_ignores_is_refused(capsys, argv, words):
    one_line_error(capsys, ["sim", "run", "velocity-step"] + argv, words)
    one_line_error(capsys, ["sim", "run", "zigzag"] + argv, words)


def test_a_waypoint_speed_above_the_robots_top_speed_is_refused_naming_the_row(tmp_path, capsys):
    path = tmp_path / "wp.csv"
    path.write_text("x_m,y_m,v_m_s\n0,0,0.5\n1,0,100\n")
    one_line_error(capsys, ["sim", "run", "path", "--file", str(path)],
                   ("line 3", "v_m_s 100", "top speed, 1.4 m/s", "0.035 m x w_max 40 rad/s"))
    path.write_text("x_m,y_m,v_m_s\n0,0,0.5\n1,0,1.2\n")
    one_line_error(capsys, ["sim", "run", "path", "--file", str(path), "--w-max", "20"],
                   ("line 3", "top speed, 0.7 m/s"))


def test_budget_checks_every_speed_before_the_first_run(capsys, monkeypatch):
    from sim import budget

    monkeypatch.setattr(budget, "run", lambda *a, **k: pytest.fail("ran"))
    one_line_error(capsys, ["sim", "budget", "--speed", "40", "200"], ("--speed 200", "at most 100 rad/s"))


@pytest.mark.parametrize("argv, words", [(["sim", "encoders", "--duration", "0.0001"], "must be >= 0.2"),
                                         (["sim", "budget", "--duration", "0.1"], "must be >= 1.0")])
def test_too_short_durations_are_refused_by_the_parser(capsys, argv, words):
    usage_error(capsys, argv, ("--duration", words))


def test_a_starved_encoder_row_says_what_time_its_counts_cover(capsys, monkeypatch):
    from ddr import encbudget

    short, long_ = encbudget.measure(4, 60, 0.2), encbudget.measure(4, 60, 2.0)
    assert short["starved"] and long_["starved"]
    # (what the counts cover depends on the calibrated callback costs: 0.52 s at cbc8a7d's table)
    assert short["ideal_counts"] == long_["ideal_counts"] and short["covered_s"] == long_["covered_s"]
    assert 0.3 < short["covered_s"] < 0.8, short
    assert encbudget.measure(4, 10, 0.2)["covered_s"] == 0.2
    monkeypatch.setattr(encbudget, "table", lambda **k: [short, encbudget.measure(4, 10, 0.2)])
    monkeypatch.setattr(encbudget, "default_mode", lambda rows, rated: None)
    assert main(["sim", "encoders", "--duration", "2"]) == 0
    out = capsys.readouterr().out
    assert "covered_s" in out.splitlines()[0] and "not the 2 s asked for" in out


def test_budget_help_shows_a_plain_percent(capsys):
    with pytest.raises(SystemExit):
        main(["sim", "budget", "--help"])
    out = capsys.readouterr().out
    assert "20 % of the period" in out and "%%" not in out


def test_an_unknown_scenario_lists_every_scenario(capsys):
    one_line_error(capsys, ["sim", "run", "bogus"], "point, points, circle, lemniscate, zigzag, path, velocity-step, "
                   "windup")


def test_integer_flags_take_a_whole_float_and_name_a_fraction():
    from ddr import cli

    args = cli.build_parser().parse_args(["monitor", "--count", "1e9", "--baud", "1.152e5"])
    assert args.count == 1000000000 and isinstance(args.count, int) and args.baud == 115200


@pytest.mark.parametrize("text, words", [("1.5", "must be a whole number"), ("1e400", "must be a whole number"),
                                         ("x", "not a number")])
def test_a_fractional_integer_flag_is_refused(capsys, text, words):
    usage_error(capsys, ["monitor", "--count", text], ("--count", words))


def test_tables_print_dash_yes_and_no(capsys):
    from ddr import cli

    cli.print_table([{"a": None, "b": True, "c": False, "d": 1.5}], ["a", "b", "c", "d"])
    assert capsys.readouterr().out.splitlines()[1].split() == ["-", "yes", "no", "1.5"]
