# Issue 10's rough edges, each as a new user met it: no hang or runaway memory, no traceback on a closed pipe or a
# full disk, no output left behind by a later failure, nonsense refused in one line, names a person can read, help.
import io
import json
import re

import pytest

from ddr import cli, models
from ddr.cli import main
from ddr.errors import DdrError

GOOD = {"order": 1, "K": 0.055, "tau_s": 0.1, "deadzone_duty": 82.0, "omega_max_rad_s": 50.0, "fit_percent": 99}


def one_line_error(capsys, argv, words, code=2):
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert err.startswith("ddr: error:") and "\n" not in err, err
    for w in words if isinstance(words, tuple) else (words,):
        assert w in err, err
    return err


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    for exp in ("step", "staircase"):
        assert main(["sim", "bench-motor", exp, "--csv", str(d / (exp + ".csv"))]) == 0
    return [str(d / "step.csv"), str(d / "staircase.csv")]


# hangs and runaway growth ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("ms", ["1", "1.001", "1.5"])
def test_gc_interval_too_close_to_the_pause_is_refused_before_any_run(capsys, ms):
    one_line_error(capsys, ["sim", "encoders", "--gc-interval-ms", ms], ("--gc-interval-ms", "at least 2 ms"))


def test_the_irq_model_itself_refuses_a_gc_that_takes_over_half_the_cpu():
    from sim.irq import IrqService

    with pytest.raises(ValueError):
        IrqService({"gc_interval_us": 1001.0})
    IrqService({"gc_interval_us": 2000.0})


@pytest.mark.parametrize("key, value, words", [
    ("K", 1e9, "K 1e+09 is outside 0.0001 to 1 rad/s per duty"),
    ("omega_max_rad_s", 1e9, "omega_max_rad_s 1e+09 is outside 0.1 to 327 rad/s"),
    ("tau_s", 1e-6, "tau_s 1e-06 is outside 0.001 to 10 s"),
])
def test_a_wild_model_is_refused_with_its_sane_range(tmp_path, capsys, key, value, words):
    path = tmp_path / "wild.json"
    path.write_text(json.dumps({"l": dict(GOOD, **{key: value}), "r": GOOD}))
    one_line_error(capsys, ["sim", "run", "velocity-step", "--model", str(path)], words)
    with pytest.raises(DdrError):
        models.load_model(str(path))  # tune reads models through the same check


def test_the_simulator_holds_the_same_limits():
    from sim.plant import MotorPlant

    with pytest.raises(ValueError, match="omega_max_rad_s"):
        MotorPlant(dict(GOOD, omega_max_rad_s=1e9))


# tracebacks --------------------------------------------------------------------------------------------------------

class _Closed(io.StringIO):
    def __init__(self, exc):
        super().__init__()
        self.exc = exc

    def write(self, s):
        raise self.exc


def test_a_closed_pipe_ends_quietly(monkeypatch, capsys):
    monkeypatch.setattr(cli, "print_table", lambda *a: (_ for _ in ()).throw(BrokenPipeError(32, "Broken pipe")))
    assert main(["sim", "run", "velocity-step"]) == 141
    assert "Traceback" not in capsys.readouterr().err


def test_a_full_disk_on_stdout_is_one_line_and_fails(monkeypatch, capsys):
    monkeypatch.setattr(cli, "print_table", lambda *a: (_ for _ in ()).throw(OSError(28, "No space left on device")))
    one_line_error(capsys, ["sim", "run", "velocity-step"], "No space left on device", code=1)


def test_sim_faults_into_dev_full_is_one_line(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", "import sys; from ddr.cli import main; sys.exit(main())",
                           "sim", "run", "velocity-step"], stdout=open("/dev/full", "w"), stderr=subprocess.PIPE,
                          text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1] == "ddr: error: cannot write the output: No space left on device"
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr


# outputs left behind ---------------------------------------------------------------------------------------------

def test_sysid_with_a_bad_plot_suffix_writes_no_model(tmp_path, capsys, logs):
    out = tmp_path / "m.json"
    one_line_error(capsys, ["sysid", *logs, "--out", str(out), "--plot", str(tmp_path / "x.txt")], "must end in")
    assert not out.exists()


def test_tune_with_a_plot_in_no_folder_writes_no_gains(tmp_path, capsys):
    model, out = tmp_path / "m.json", tmp_path / "g.json"
    models.save_json(str(model), {"l": GOOD, "r": GOOD})
    one_line_error(capsys, ["tune", str(model), "--out", str(out), "--plot", "/nonexistent/t.png"], "no folder")
    assert not out.exists()


def test_a_failed_write_leaves_neither_output_nor_temporary_files(tmp_path, capsys, monkeypatch):
    from ddr import plot

    def broken(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plot, "velocity_comparison", broken)
    csv, png = tmp_path / "ok.csv", tmp_path / "x.png"
    one_line_error(capsys, ["sim", "run", "velocity-step", "--csv", str(csv), "--plot", str(png)], "No space left")
    assert list(tmp_path.iterdir()) == []


def test_outputs_replace_atomically_and_keep_a_readable_mode(tmp_path):
    from ddr import outputs

    path = tmp_path / "g.json"
    path.write_text("old")
    outputs.write_all([(str(path), lambda p: open(p, "w").write("new"))])
    assert path.read_text() == "new" and list(tmp_path.iterdir()) == [path]
    def fails(p):
        raise OSError(5, "Input/output error")

    with pytest.raises(DdrError, match="Input/output error"):
        outputs.write_all([(str(path), lambda p: open(p, "w").write("x")), (str(tmp_path / "b"), fails)])
    assert path.read_text() == "new" and list(tmp_path.iterdir()) == [path]


def test_demo_checks_its_folder_before_the_runs(tmp_path, capsys, monkeypatch):
    from ddr import robotrun

    monkeypatch.setattr(robotrun, "run", lambda *a, **k: pytest.fail("ran before checking the folder"))
    afile = tmp_path / "afile"
    afile.write_text("")
    one_line_error(capsys, ["sim", "demo", "--out-dir", str(afile / "sub")], "cannot")
    one_line_error(capsys, ["sim", "demo", "--out-dir", str(afile)], "not a folder")


# nonsense accepted -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("target, words", [("1e9", "1 <= |target| <= 50 rad/s"), ("0", "1 <= |target| <= 50 rad/s")])
def test_a_step_target_must_be_nonzero_and_within_the_bound(capsys, target, words):
    one_line_error(capsys, ["sim", "run", "velocity-step", "--target", target], words)


def test_windup_refuses_a_target_it_would_ignore(capsys):
    one_line_error(capsys, ["sim", "run", "windup", "--target", "10"], "--target is for the velocity-step")


def test_kp_beyond_the_safe_range_is_refused(capsys):
    one_line_error(capsys, ["sim", "run", "velocity-step", "--kp", "1e300"], ("--kp", "duty per rad/s"))


def test_sysid_window_is_bounded_by_the_data(capsys, logs):
    err = one_line_error(capsys, ["sysid", *logs, "--window", "100000"], ("--window 100000 ticks", "at most "))
    assert 5 < int(re.search(r"at most (\d+) ticks", err).group(1)) < 100  # the plateaus' length (simulated logs)


def test_sysid_cpr_must_agree_with_the_logs(capsys, logs):
    one_line_error(capsys, ["sysid", *logs, "--cpr", "99999999"], ("--cpr 99999999", "give 390"))


def test_sim_serve_refuses_a_store_in_no_folder(capsys):
    err = one_line_error(capsys, ["sim", "serve", "--store", "/nonexistent/dir/x.json"], "/nonexistent/dir")
    assert "simulated slave on" not in err


# hard to read ----------------------------------------------------------------------------------------------------

def test_windup_reports_an_undershoot(capsys):
    assert main(["sim", "run", "windup"]) == 0
    out = capsys.readouterr().out
    assert "undershoot_percent" in out and "overshoot" not in out
    assert main(["sim", "run", "windup", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["undershoot_percent"] == r["overshoot_percent"]  # the old key kept one release


def test_encoder_count_error_is_named_and_explained(capsys):
    from ddr import encbudget

    row = encbudget.measure(1, 40, duration_s=0.5, hint=False)
    assert row["count_error"] > row["ideal_counts"]  # edges counted the wrong way are off by 2 each
    assert main(["sim", "encoders", "--duration", "0.2", "--rated", "10"]) == 0  # (0.2 s: the shortest taken)
    out = capsys.readouterr().out
    assert "count_error" in out.splitlines()[0] and "wrong way is off by 2" in out


def test_faults_prints_a_table_and_a_verdict(capsys):
    assert main(["sim", "faults"]) == 0
    out = capsys.readouterr().out
    assert "{" not in out
    lines = out.splitlines()
    assert lines[0].split() == ["figure", "value", "must", "be", "verdict"]
    assert any(line.startswith("crashes") and line.rstrip().endswith("PASS") for line in lines)
    assert lines[-1] == "PASS: 4 of 4 invariants hold"


def test_acks_and_telemetry_read_by_name():
    from common import messages as M
    from ddr.link import Message

    assert repr(Message(M.ACK, 9, 0, (M.SET_GAINS, 143, M.OK), 0.0)) == "ACK SET_GAINS seq 143: OK"
    text = str(Message(M.TELEMETRY, 7, 0, (10, 0, 0, 0, 0, 0, 0, 0, 0, M.ARMED, M.FLAG_SATURATED), 0.0))
    assert "mode=ARMED" in text and "flags=SATURATED" in text


def test_bench_labels_what_this_machine_timed(capsys, monkeypatch):
    from ddr import bench

    monkeypatch.setattr(bench, "run_all", lambda progress=None: {"sim_realtime_factor": 40.0, "cpu_load": 50.0})
    assert main(["bench"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "timed on this machine" in out[0]
    assert out[1].endswith("*") and not out[2].endswith("*")
    assert main(["bench", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["measured_here"] == ["sim_realtime_factor"]


# help --------------------------------------------------------------------------------------------------------------

def test_version(capsys):
    from importlib import metadata

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == "ddr " + metadata.version("ddr")


def test_a_missing_subcommand_lists_them(capsys):
    assert main(["sim"]) == 2
    err = capsys.readouterr().err
    assert "sim_command" not in err and "encoders" in err and "faults" in err


MINE = ("sim run", "sim demo", "sim compare", "sim encoders", "sim bench-motor", "sim faults", "sim budget",
        "sim serve", "sysid", "tune", "bench")


def _subparser(path):
    p = cli.build_parser()
    for word in path.split():
        p = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction").choices[word]
    return p


@pytest.mark.parametrize("path", MINE)
def test_every_command_has_a_description_an_example_and_help_with_defaults(path):
    p = _subparser(path)
    assert p.description and "ddr " + path in (p.epilog or ""), path
    for a in p._actions:
        if a.dest in ("help",):
            continue
        assert a.help, (path, a.option_strings or a.dest)
    text = p.format_help()
    for a in p._actions:
        if a.option_strings and a.default not in (None, False, "==SUPPRESS==") and not a.required:
            assert "default" in (a.help or "") or "(default: " in text, (path, a.option_strings)


def test_sysid_side_order_seed_json_have_help():
    text = _subparser("sysid").format_help()
    for flag in ("--side", "--order", "--json", "--out", "--plot"):
        line = next(line for line in text.splitlines() if line.strip().startswith(flag))
        assert len(line.split()) > 2 or flag in ("--json",), line


# one name per concept --------------------------------------------------------------------------------------------

def test_demo_out_is_out_dir_and_the_old_spelling_warns(tmp_path, capsys, monkeypatch):
    seen = {}
    monkeypatch.setattr(cli, "cmd_sim_demo", lambda args: seen.setdefault("dir", args.out_dir) and 0)
    p = cli.build_parser()
    args = p.parse_args(["sim", "demo", "--out", str(tmp_path)])
    assert args.out_dir == str(tmp_path)
    assert "--out is now --out-dir" in capsys.readouterr().err
    assert p.parse_args(["sim", "demo", "--out-dir", "x"]).out_dir == "x"


def test_bench_motor_trace_is_csv_as_in_sim_run(tmp_path, capsys):
    path = tmp_path / "s.csv"
    assert main(["sim", "bench-motor", "step", "--csv", str(path), "--hold", "0.2"]) == 0
    assert "\nt_s," in path.read_text()
    assert "--csv FILE.csv" in _subparser("sim bench-motor").format_usage()


# progress --------------------------------------------------------------------------------------------------------

def test_progress_is_plain_lines_off_a_terminal():
    from ddr.progress import Reporter

    out = io.StringIO()
    r = Reporter(out)
    for i in range(1, 4):
        r(i, 3, "side %d" % i)
    assert out.getvalue() == "ddr: 1/3 side 1\nddr: 2/3 side 2\nddr: 3/3 side 3\n"


def test_progress_on_a_terminal_is_a_bar():
    from ddr.progress import Reporter

    class Tty(io.StringIO):
        def isatty(self):
            return True

    out = Tty()
    r = Reporter(out)
    r(1, 2)
    r(2, 2)
    assert "2/2" in out.getvalue() and "\n" in out.getvalue()


def test_sysid_reports_progress(capsys, logs):
    assert main(["sysid", *logs]) == 0
    err = capsys.readouterr().err
    assert "ddr: 4/4 side r cross-validated" in err


# plots -----------------------------------------------------------------------------------------------------------

def _figures(monkeypatch):
    import matplotlib.pyplot as plt

    figs = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figs.append(fig))
    return figs


def test_velocity_plot_shows_both_wheels_with_units(tmp_path, monkeypatch):
    figs = _figures(monkeypatch)
    assert main(["sim", "run", "velocity-step", "--plot", str(tmp_path / "v.png")]) == 0
    ax_w, ax_u = figs[0].axes
    labels = [t.get_text() for t in ax_w.get_legend().get_texts()]
    assert any(x.startswith("left") for x in labels) and any(x.startswith("right") for x in labels)
    assert ax_w.get_ylabel() == "wheel speed, rad/s" and "1023" in ax_u.get_ylabel()
    assert ax_u.get_legend() is not None


def test_sysid_plot_has_time_axes_and_the_data_over_the_model(tmp_path, monkeypatch, logs):
    figs = _figures(monkeypatch)
    assert main(["sysid", *logs, "--plot", str(tmp_path / "s.png")]) == 0
    ax = figs[0].axes[0]
    assert ax.get_xlabel() == "time, s" and "left" in ax.get_title()
    model, logged = ax.get_lines()[:2]
    assert logged.get_zorder() > model.get_zorder()


def test_tune_plot_has_a_column_per_wheel(tmp_path, monkeypatch):
    figs = _figures(monkeypatch)
    model = tmp_path / "m.json"
    models.save_json(str(model), {"l": GOOD, "r": dict(GOOD, K=0.05)})
    assert main(["tune", str(model), "--plot", str(tmp_path / "t.png")]) == 0
    titles = [a.get_title() for a in figs[0].axes]
    assert "left wheel" in titles and "right wheel" in titles
    assert all("1023" in a.get_ylabel() for a in figs[0].axes if "duty" in a.get_ylabel())
