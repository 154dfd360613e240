# System identification: known parameters back from synthetic logs (seeds, 5 % noise, both orders, both
# directions), the fit formula by hand, the simulated bench end to end, and clear errors for bad logs.
import csv

import numpy as np
import pytest

from ddr import experiments, hwmodel, sysid
from ddr.cli import main
from ddr.errors import DdrError

DT = 0.01
TRUE1 = {"order": 1, "K": 0.048, "tau_s": 0.12, "deadzone_duty": 95.0, "omega_max_rad_s": 44.0}
TRUE2 = {"order": 2, "K": 0.052, "tau_s": 0.05, "zeta": 0.55, "wn": 28.0, "deadzone_duty": 70.0,
         "omega_max_rad_s": 47.0}


def duties(profile):
    levels, hold = experiments.PROFILES[profile]()
    n = int(round(experiments.duration(levels, hold) / DT))
    return np.array([experiments.duty_at(levels, hold, (k + 0.5) * DT) for k in range(n)], dtype=float)


def write_log(path, model, profile, noise, seed, sides=("l", "r")):
    rng = np.random.default_rng(seed)
    u = duties(profile)
    w = hwmodel.simulate(model, u, DT)
    rms = np.sqrt(np.mean(w * w))
    cols = {}
    for s in ("l", "r"):
        on = s in sides
        cols["duty_" + s] = u if on else np.zeros_like(u)
        cols["omega_" + s] = (w if on else np.zeros_like(w)) + noise * rms * rng.standard_normal(u.size)
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["t_s", "duty_l", "duty_r", "omega_l", "omega_r"])
        for k in range(u.size):
            wr.writerow([(k + 1) * DT, cols["duty_l"][k], cols["duty_r"][k], cols["omega_l"][k], cols["omega_r"][k]])
    return str(path)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_first_order_parameters_come_back(tmp_path, seed, noise):
    files = [write_log(tmp_path / "step.csv", TRUE1, "step", noise, seed),
             write_log(tmp_path / "stair.csv", TRUE1, "staircase", noise, seed + 10)]
    res = sysid.identify(files, order="1", window=0)  # raw speed, no moving average
    for side in ("l", "r"):
        m = res["sides"][side]["model"]
        assert m["K"] == pytest.approx(TRUE1["K"], rel=0.03)
        assert m["tau_s"] == pytest.approx(TRUE1["tau_s"], rel=0.03)
        assert abs(m["deadzone_duty"] - TRUE1["deadzone_duty"]) <= 5.0
        assert m["omega_max_rad_s"] == pytest.approx(TRUE1["omega_max_rad_s"], rel=0.03)
        assert min(res["sides"][side]["fits"]) >= 90.0


@pytest.mark.parametrize("seed", [0, 1])
def test_second_order_parameters_come_back_and_auto_picks_order_2(tmp_path, seed):
    files = [write_log(tmp_path / "step.csv", TRUE2, "step", 0.05, seed),
             write_log(tmp_path / "stair.csv", TRUE2, "staircase", 0.05, seed + 10)]
    m = sysid.identify(files, order="auto", window=0)["sides"]["l"]["model"]
    assert m["order"] == 2
    assert m["K"] == pytest.approx(TRUE2["K"], rel=0.03)
    assert m["zeta"] == pytest.approx(TRUE2["zeta"], rel=0.05)
    assert m["wn"] == pytest.approx(TRUE2["wn"], rel=0.05)
    assert abs(m["deadzone_duty"] - TRUE2["deadzone_duty"]) <= 5.0


def test_step_estimates_alone_are_close(tmp_path):
    f = write_log(tmp_path / "step.csv", TRUE1, "step", 0.0, 0)
    rec = sysid.read_csv(f)
    st = sysid.steps(rec, "l")
    assert len(st) == 4  # four steps out of rest, two each way
    assert all(abs(s[2] - TRUE1["tau_s"]) < 0.015 for s in st)  # 63.2 % time, to a tick


def test_fit_percent_by_hand():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert hwmodel.fit_percent(y, y) == 100.0
    assert hwmodel.fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    # residual norm 1, deviation norm sqrt(5): 100 * (1 - 1/sqrt(5))
    assert hwmodel.fit_percent(y, y + np.array([1.0, 0, 0, 0])) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))


def test_cross_validation_and_coupling_tables(tmp_path):
    files = [write_log(tmp_path / "a.csv", TRUE1, "staircase", 0.05, 1),
             write_log(tmp_path / "b.csv", TRUE1, "step", 0.05, 2),
             write_log(tmp_path / "c.csv", TRUE1, "step", 0.05, 3, sides=("r",))]
    res = sysid.identify(files, order="1", window=0)
    cv = res["sides"]["r"]["cross_validation"]
    assert len(cv) == 3 and all(len(row) == 3 for row in cv)
    assert res["sides"]["l"]["coupling_fraction"] is not None  # c.csv drives only the right wheel


def test_the_simulated_bench_identifies_the_simulators_motor(tmp_path, capsys):
    step, stair, model = tmp_path / "step.csv", tmp_path / "stair.csv", tmp_path / "model.json"
    assert main(["sim", "bench-motor", "step", "--out", str(step)]) == 0
    assert main(["sim", "bench-motor", "staircase", "--out", str(stair)]) == 0
    assert main(["sysid", str(step), str(stair), "--order", "1", "--out", str(model), "--json"]) == 0
    out = capsys.readouterr().out
    import json

    doc = json.loads(out.splitlines()[-1])["model"]
    assert doc["l"]["K"] == pytest.approx(0.055, rel=0.03)
    # with the firmware's moving average modelled. The simulated bench applies each duty when the tick's work is
    # done, about 1.9 ms after the logged time (the CPU model, docs/cpu.md): a dead time a first-order fit reads as
    # about 3 % more tau. The brief's 3 % is for synthetic data without it (test_sysid's own synthetic tests).
    assert doc["l"]["tau_s"] == pytest.approx(0.1, rel=0.04)
    assert abs(doc["r"]["deadzone_duty"] - 82.0) <= 5.0
    assert model.exists()


@pytest.mark.parametrize("text, words", [
    ("t_s,duty_l,omega_l\n" + "0.01,0,0\n" * 60, "lacks the columns"),
    ("t_s,duty_l,duty_r,omega_l,omega_r\n" + "0.01,0,0,0,0\n" * 10, "needs at least"),
    ("t_s,duty_l,duty_r,omega_l,omega_r\n" + "".join("%g,0,0,0,0\n" % (k * 0.01) for k in range(1, 100)),
     "no log drives side"),
    ("t_s,duty_l,duty_r,omega_l,omega_r\n" + "".join("%g,300,300,5,5\n" % (k * 0.01) for k in range(1, 100)),
     "no step out of rest"),
    ("t_s,duty_l,duty_r,omega_l,omega_r\n" + "".join("%g,300,300,nan,5\n" % (k * 0.01) for k in range(1, 100)),
     "not finite"),
])
def test_bad_logs_are_one_clear_error(tmp_path, capsys, text, words):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    assert main(["sysid", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ddr: error:") and words in err and "\n" not in err


def test_read_csv_refuses_non_numbers(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t_s,duty_l,duty_r,omega_l,omega_r\n" + "0.01,a,0,0,0\n" * 60)
    with pytest.raises(DdrError, match="row 2: duty_l is not a number"):
        sysid.read_csv(str(p))


def test_coupling_is_measured_when_the_plant_has_it(tmp_path):
    from sim.slave_sim import SlaveSim

    levels, hold = experiments.PROFILES["step"]()
    sim = SlaveSim(coupling=0.1)
    trace = sim.run(experiments.duration(levels, hold),
                    duties=lambda t: (experiments.duty_at(levels, hold, t), 0.0))
    path = tmp_path / "left_only.csv"
    trace.write_csv(str(path))
    c = sysid.coupling([sysid.read_csv(str(path))], "r")
    assert c == pytest.approx(0.1, abs=0.01)


def test_extra_columns_blank_lines_a_bom_and_oversized_duties_are_fine(tmp_path):
    src = write_log(tmp_path / "s.csv", TRUE1, "staircase", 0.0, 0)
    rows = open(src).read().splitlines()
    text = "\ufeff" + rows[0] + ",note\n" + "".join(r.replace(",1020,", ",1500,") + ",x\n\n" for r in rows[1:])
    p = tmp_path / "odd.csv"
    p.write_text(text, encoding="utf-8")
    m = sysid.identify([str(p)], order="1", window=0)["sides"]["l"]["model"]
    assert m["K"] == pytest.approx(TRUE1["K"], rel=0.03)


def test_bench_logs_record_the_duty_applied_from_each_tick(tmp_path):
    # the same convention as closed-loop telemetry: a step's first row has the new duty, its speed the old state
    from sim.slave_sim import SlaveSim

    trace = SlaveSim(noise_rad_s=0.0).run(0.2, duties=lambda t: (600.0, 0.0) if t >= 0.1 else (0.0, 0.0))
    duty, w = trace["duty_l"], trace["omega_true_l"]
    first = int(np.argmax(duty > 0))
    assert abs(w[first]) < 0.01 and w[first + 1] > 0.1
