# Tuning: the formulas against closed-form cases, the optimiser on the nonlinear model, the JSON contracts, and
# the tuned gains accepted by the firmware and the simulator.
import json
import math

import pytest

from ddr import models, tune
from ddr.cli import main
from ddr.errors import DdrError
from sim.plant import DEFAULT_MOTOR
from slave import config

MODEL = {"l": dict(DEFAULT_MOTOR), "r": dict(DEFAULT_MOTOR)}


def test_pole_placement_closed_form():
    # K/(tau s + 1) with PI: tau s^2 + (1 + K kp) s + K ki = tau (s^2 + 2 zeta wn s + wn^2)
    K, tau, zeta, wn = 15.0, 0.1, 0.9, 30.0
    kp, ki = tune.pole_placement(K, tau, zeta, wn)
    assert kp == pytest.approx(0.2933, abs=1e-4) and ki == pytest.approx(6.0)
    assert (1 + K * kp) / tau == pytest.approx(2 * zeta * wn)
    assert K * ki / tau == pytest.approx(wn * wn)


def test_too_slow_a_design_is_refused():
    with pytest.raises(DdrError, match="too slow"):
        tune.pole_placement(0.055, 0.1, 0.9, 3.0)


def test_damping_from_overshoot():
    assert tune.zeta_from_overshoot(100 * math.exp(-math.pi * 0.5 / math.sqrt(0.75))) == pytest.approx(0.5)
    with pytest.raises(DdrError):
        tune.zeta_from_overshoot(0.0)


def test_loop_simulation_settles_on_an_unsaturated_step():
    sim = tune.LoopSim(DEFAULT_MOTOR)
    kp, ki = tune.pole_placement(0.055, 0.1, 1.0, 20.0)
    t, w, u = sim.run(kp, ki, 2, 30.0, lambda s: 10.0, 1.5)
    assert abs(w[-20:].mean() - 10.0) < 0.3
    assert max(abs(u)) <= 1023


def test_tuned_gains_beat_no_antiwindup_and_fit_the_firmware(tmp_path):
    g = tune.tune(MODEL, do_optimize=True)
    for side in ("l", "r"):
        d = g[side]["design"]
        assert d["step_0.9_overshoot_percent"] < 2.0
        assert d["step_0.9_iae"] < 0.8 * d["no_awc_iae"]
        assert g[side]["kp_e4"] == int(round(g[side]["kp"] * 1e4))
    path = tmp_path / "gains.json"
    models.save_json(str(path), g)
    cfg = models.load_gains(str(path))
    assert config.merged(cfg)["gains_l"]["ki"] == g["l"]["ki"]
    p = g["position"]
    assert p["k_rho"] > 0 and p["k_beta"] < 0 and p["k_alpha"] > p["k_rho"]


def test_model_json_round_trip(tmp_path):
    path = tmp_path / "m.json"
    models.save_json(str(path), MODEL)
    assert models.load_model(str(path)) == MODEL


@pytest.mark.parametrize("doc, words", [
    ({"l": {}}, 'needs sides'),
    ({"l": {"order": 1}, "r": {}}, "lacks K"),
    ({"l": dict(DEFAULT_MOTOR, order=3), "r": DEFAULT_MOTOR}, "order must be 1 or 2"),
    ({"l": dict(DEFAULT_MOTOR, K=-1), "r": DEFAULT_MOTOR}, "K must be > 0"),
])
def test_bad_model_files_are_one_clear_error(tmp_path, capsys, doc, words):
    path = tmp_path / "m.json"
    path.write_text(json.dumps(doc))
    assert main(["tune", str(path)]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_cli_tune_then_simulate_with_model_and_gains(tmp_path, capsys):
    m, g, png = tmp_path / "m.json", tmp_path / "g.json", tmp_path / "t.png"
    models.save_json(str(m), MODEL)
    assert main(["tune", str(m), "--settling", "0.3", "--overshoot", "5", "--out", str(g), "--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    assert main(["sim", "run", "velocity-step", "--model", str(m), "--gains", str(g), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    design = json.loads(g.read_text())["l"]["design"]
    # tune's own loop model and the full simulator (edge-level encoders, IRQ model) agree on these gains
    assert r["counts_lost"] == 0
    assert abs(r["overshoot_percent"] - design["step_0.9_overshoot_percent"]) < 1.5
    assert abs(r["iae"] - design["step_0.9_iae"]) < 0.15 * design["step_0.9_iae"]
    assert main(["sim", "run", "velocity-step", "--gains", str(tmp_path / "missing.json")]) == 2
