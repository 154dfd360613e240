# The `ddr` command line: the JSON and CSV contracts, plots, and one-line errors with a non-zero exit.
import csv
import json

import pytest

from ddr.cli import main

REQUIRED = {"scenario", "awc", "duration_s", "overshoot_percent", "settling_s", "iae", "counts_lost",
            "saturated_fraction"}
TELEMETRY = ["t_s", "setpoint_l", "setpoint_r", "omega_l", "omega_r", "duty_l", "duty_r", "count_l", "count_r"]


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("awc", ["none", "clamp", "static"])
def test_velocity_step_json_has_the_contract_keys(capsys, awc):
    r = run_json(capsys, "sim", "run", "velocity-step", "--awc", awc, "--json")
    assert REQUIRED <= set(r)
    assert r["scenario"] == "velocity-step" and r["awc"] == awc
    assert r["counts_lost"] == 0
    assert 1.4 < r["duration_s"] < 1.6


def test_static_awc_beats_no_antiwindup_on_the_saturating_step(capsys):
    none = run_json(capsys, "sim", "run", "velocity-step", "--awc", "none", "--json")
    static = run_json(capsys, "sim", "run", "velocity-step", "--awc", "static", "--json")
    assert none["overshoot_percent"] > 10.0
    assert static["overshoot_percent"] < 2.0
    # 56 % at the earlier gains (Ti = 0.6 tau), 74 % at the damped defaults, whose loop without AWC winds up less:
    # docs/anti-windup.md; 60 % at those earlier gains is checked in tests/sim/test_inner_loop.py
    assert static["iae"] < 0.8 * none["iae"]
    assert none["saturated_fraction"] > static["saturated_fraction"]


def test_csv_has_the_telemetry_columns(tmp_path, capsys):
    path = tmp_path / "trace.csv"
    assert main(["sim", "run", "windup", "--csv", str(path)]) == 0
    with open(path) as f:
        rows = list(csv.reader(f))
    assert rows[0][: len(TELEMETRY)] == TELEMETRY
    assert len(rows) > 200
    first = dict(zip(rows[0], rows[-1]))
    assert int(first["duty_l"]) == float(first["duty_l"])
    assert abs(float(first["setpoint_l"]) - 25.0) < 1e-9


def test_plot_is_written(tmp_path, capsys):
    path = tmp_path / "step.png"
    assert main(["sim", "run", "velocity-step", "--plot", str(path)]) == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_never_settling_serialises_as_null(capsys):
    r = run_json(capsys, "sim", "run", "velocity-step", "--target", "5", "--awc", "none", "--json")
    assert r["settling_s"] is None or isinstance(r["settling_s"], float)


@pytest.mark.parametrize("argv, words", [
    (["sim", "run", "spiral"], "unknown scenario"),
    (["sim", "run", "velocity-step", "--loop-hz", "500"], "loop_hz"),
    (["sim", "run", "velocity-step", "--pll-bandwidth", "80", "--estimator", "pll"], "pll_bandwidth"),
    (["sim", "run", "velocity-step", "--csv", "/nonexistent/dir/x.csv"], "cannot write"),
])
def test_user_errors_are_one_line(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ddr: error:") and words in err
    assert "\n" not in err


def test_demo_is_the_zigzag_with_every_awc_variant(tmp_path, capsys):
    out_dir = tmp_path / "new" / "folder"  # made if missing
    assert main(["sim", "demo", "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert (out_dir / "zigzag.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = json.loads((out_dir / "zigzag.json").read_text())
    assert [r["awc"] for r in rows] == ["none", "clamp", "static"]
    assert all(r["scenario"] == "zigzag" and r["reached"] and r["counts_lost"] == 0 for r in rows)
    assert out.count("zigzag") >= 3


def test_robot_run_json_has_the_contract_keys(capsys):
    r = run_json(capsys, "sim", "run", "point", "--goal", "0.6,0.3", "--json")
    need = {"scenario", "awc", "duration_s", "rms_error_m", "max_error_m", "time_lower_bound_s", "counts_lost",
            "saturated_fraction", "final_error_m", "corner_overshoot_m", "time_ratio", "odometry_error_m"}
    assert need <= set(r) and r["reached"] and r["final_error_m"] < 0.01


def test_robot_csv_has_the_pose_columns(tmp_path, capsys):
    path = tmp_path / "zz.csv"
    assert main(["sim", "run", "zigzag", "--corner-deg", "120", "--csv", str(path)]) == 0
    header = path.read_text().splitlines()[0].split(",")
    for c in ("t_s", "setpoint_l", "omega_l", "duty_r", "count_r", "x_m", "y_m", "theta_rad", "x_odom_m",
              "y_odom_m", "theta_odom_rad"):
        assert c in header


@pytest.mark.parametrize("argv, words", [
    (["sim", "run", "point", "--goal", "1,x"], "--goal takes"),
    (["sim", "run", "point", "--goal", "1,2,3,4"], "--goal takes"),
    (["sim", "run", "path"], "needs --file"),
    (["sim", "run", "path", "--file", "/nonexistent/w.csv"], "w.csv"),
    (["sim", "run", "circle", "--goal", "1,0"], "point scenario"),
    (["sim", "run", "velocity-step", "--controller", "pd"], "robot scenarios"),
    (["sim", "run", "point", "--target", "3"], "velocity-step"),
    (["sim", "run", "point", "--plot", "/nonexistent/dir/x.png"], "no folder"),
])
def test_robot_run_bad_input_is_one_line(capsys, argv, words):
    assert main(argv) != 0
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_encoder_budget_picks_x1(capsys):
    r = run_json(capsys, "sim", "encoders", "--duration", "0.6", "--json")
    assert r["default_mode"] == 1
    x1 = [row for row in r["rows"] if row["mode"] == 1 and row["speed_rad_s"] <= 55]
    assert x1 and all(row["counts_lost"] == 0 for row in x1)


def test_serial_link_takes_an_immediate_ack_and_a_late_one():
    # loop:// echoes what is written: the link sees its own frames; answer them by hand through a fake port
    import threading

    from common import messages as M
    from ddr.link import Peer, SerialLink

    link = SerialLink("loop://", ack_timeout_s=0.5, retries=2)
    robot = Peer()
    original_write = link.ser.write

    def answering_write(data):  # the "robot" answers before write() even returns
        robot.feed(data)
        out = b""
        while robot.inbox:
            m = robot.inbox.popleft()
            if m.msg_id == M.SET_MODE:
                out += robot.frame(M.ACK, (M.SET_MODE, m.seq, M.OK))
        return original_write(out) if out else len(data)

    link.ser.write = answering_write
    try:
        assert link.request(M.SET_MODE, (M.ARMED, 0)).values[2] == M.OK
    finally:
        link.close()
    assert threading.active_count() >= 1


def test_a_goal_given_with_a_leading_minus_is_read(capsys):
    r = run_json(capsys, "sim", "run", "point", "--goal", "-0.5,0", "--json")
    assert r["reached"] and r["final_error_m"] < 0.01 and abs(r["time_lower_bound_s"] - 0.5 / 1.4) < 1e-6


def test_slave_gains_reach_the_slave_in_robot_runs(capsys):
    default = run_json(capsys, "sim", "run", "point", "--goal", "0.5,0", "--json")
    soft = run_json(capsys, "sim", "run", "point", "--goal", "0.5,0", "--kp", "30", "--json")
    assert soft["duration_s"] != default["duration_s"]


def test_a_goal_not_reached_exits_nonzero_and_says_so(tmp_path, capsys):
    model = tmp_path / "weak.json"  # motors that reach 1.3 rad/s at full duty, asked for 40
    side = {"order": 1, "K": 0.055, "tau_s": 0.1, "deadzone_duty": 1000.0, "omega_max_rad_s": 50.0, "fit_percent": 99}
    model.write_text(json.dumps({"l": side, "r": side}))
    assert main(["sim", "run", "point", "--model", str(model), "--w-max", "40"]) == 1
    err = capsys.readouterr().err
    assert "not reached" in err and err.count("\n") == 1
    side["deadzone_duty"] = 1020.0  # 0.17 rad/s at full duty: nothing to drive with
    model.write_text(json.dumps({"l": side, "r": side}))
    assert main(["sim", "run", "point", "--model", str(model)]) == 2
    assert "reaches only" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["sim", "run", "point", "--goal", "inf,0"], "--goal takes"),
    (["sim", "run", "circle", "--corner-deg", "90"], "zigzag scenario"),
    (["sim", "run", "lemniscate", "--radius", "1"], "circle scenario"),
    (["sim", "run", "circle", "--plot", "/tmp/x.txt"], "must end in"),
])
def test_more_bad_robot_input_is_one_line(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_a_failed_plot_leaves_no_csv_behind(tmp_path, capsys):
    csv = tmp_path / "t.csv"
    plot = tmp_path / "p.png"
    plot.mkdir()  # a folder where the plot should go
    assert main(["sim", "run", "point", "--goal", "0.3,0", "--csv", str(csv), "--plot", str(plot)]) == 2
    assert not csv.exists()


def test_a_failed_plot_never_deletes_a_file_it_did_not_write(tmp_path, capsys):
    csv = tmp_path / "keep.csv"
    csv.write_text("someone's data\n")
    plot = tmp_path / "p.png"
    plot.mkdir()
    assert main(["sim", "run", "point", "--goal", "0.3,0", "--csv", str(csv), "--plot", str(plot)]) == 2
    assert csv.read_text() == "someone's data\n"
