# ddr gains push|pull against the simulated slave over a real pty: a tune-format file pushed and read back
# bit-exact with its diff, pull's file (atomic, or stdout) pushed back unchanged, and bad files refused with one
# line before anything is sent.
import json
import os

import pytest

from common import messages as M
from ddr import gains, models
from ddr.cli import main
from ddr.errors import DdrError
from ddr.link import SerialLink
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim


@pytest.fixture
def robot(pty_slave):
    return pty_slave()


def tune_file(path, l_gains, r_gains, e4=True):
    """A gains file as `ddr tune --out` writes it (floats rounded to 4 places, the SET_GAINS integers, design)."""
    doc = {"version": 1, "model": "model.json", "position": {"k_rho": 1.0}}
    for side, g in (("l", l_gains), ("r", r_gains)):
        doc[side] = {"kp": g[0], "ki": g[1], "awc_gain": g[2], "design": {"zeta": 0.9}}
        if e4:
            doc[side].update(zip(("kp_e4", "ki_e4", "awc_e4"), models.gains_e4(doc[side])))
    path.write_text(json.dumps(doc, indent=2, sort_keys=True))
    return str(path)


def test_push_reads_back_bit_exact_and_shows_the_diff(robot, tmp_path, capsys):
    ep, link, path = robot
    f = tune_file(tmp_path / "g.json", (51.9001, 865.0003, 29.9999), (45.0, 400.1234, 8.0))
    assert gains.main("push", path, f, link=link) == 0
    assert ep.sim.node.gains_e4 == {"l": [519001, 8650003, 299999], "r": [450000, 4001234, 80000]}
    assert capsys.readouterr().out.splitlines() == [
        "pushed %s to %s, read back bit-exact:" % (f, path),
        "  l kp       45 -> 51.9001",
        "  l ki       375 -> 865.0003",
        "  l awc_gain 8 -> 29.9999",
        "  r kp       45 (unchanged)",
        "  r ki       375 -> 400.1234",
        "  r awc_gain 8 (unchanged)",
    ]
    with open(ep.sim.store_path) as fh:  # persisted on the board
        assert json.load(fh)["body"]["gains_e4"] == {"l": [519001, 8650003, 299999], "r": [450000, 4001234, 80000]}


def test_pull_writes_tunes_format_atomically_and_pushes_back_unchanged(robot, tmp_path, capsys):
    ep, link, path = robot
    link.request(M.SET_GAINS, (0, 519001, 8650003, 299999))
    out = tmp_path / "board.json"
    assert gains.main("pull", path, str(out), link=link) == 0
    doc = json.loads(out.read_text())
    assert doc["l"] == {"kp": 51.9001, "ki": 865.0003, "awc_gain": 29.9999, "kp_e4": 519001, "ki_e4": 8650003,
                        "awc_e4": 299999}
    assert doc["r"]["kp_e4"] == 450000 and doc["version"] == 1
    assert models.load_gains(str(out))["gains_l"]["kp"] == 51.9001  # what sim run --gains reads too
    assert sorted(os.listdir(tmp_path)) == ["board.json", "slave.json"]  # no temporary file left beside it
    saves = ep.sim.fs.saves
    capsys.readouterr()
    assert gains.main("push", path, str(out), link=link) == 0
    pushed = capsys.readouterr().out
    assert pushed.count("(unchanged)") == 6 and "->" not in pushed
    assert ep.sim.node.gains_e4["l"] == [519001, 8650003, 299999]
    assert ep.sim.fs.saves == saves + 2  # one SET_GAINS per side


def test_pull_to_stdout(robot, capsys):
    ep, link, path = robot
    assert gains.main("pull", path, "-", link=link) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["r"]["ki_e4"] == 3750000
    assert cap.err.splitlines()[0] == "l: kp 45 duty per rad/s, ki 375 duty per rad, awc_gain 8 /s (x 10^4: 450000 " \
                                      "3750000 80000)"


@pytest.mark.parametrize("content, words", [
    ({"l": [1, 2, 3]}, "side l needs kp, ki, awc_gain"),
    ("{not json", "cannot read gains file"),
    (((60.0, 100.0, 8.0), (45.0, 375.0, 8.0)), "gains_l.kp must be at most 55 duty per rad/s"),
    (((45.0, 375.0, 8.0), (45.0, 375.0, 101.0)), "gains_r.awc_gain must be at most 100 /s at 100 Hz"),
    (((45.0, 1700.0, 8.0), (45.0, 375.0, 8.0)), "gains_l.ki must be at most 1250 duty per rad"),
])
def test_a_bad_file_is_one_line_and_nothing_is_sent(robot, tmp_path, capsys, content, words):
    ep, link, path = robot
    f = tmp_path / "bad.json"
    if isinstance(content, tuple):
        tune_file(f, *content)
    else:
        f.write_text(content if isinstance(content, str) else json.dumps(content))
    frames = ep.sim.node.parser.frames
    assert main(["gains", "push", "--port", path, str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ddr: error: ") and words in err
    ep.advance(0.05)
    assert ep.sim.node.parser.frames == frames  # not a byte reached the board


def test_e4_integers_that_disagree_with_the_floats_are_refused(robot, tmp_path):
    ep, link, path = robot
    f = tmp_path / "g.json"
    tune_file(f, (45.0, 375.0, 8.0), (45.0, 375.0, 8.0))
    doc = json.loads(f.read_text())
    doc["l"]["kp_e4"] = 450001
    f.write_text(json.dumps(doc))
    with pytest.raises(DdrError, match=r"side l: kp 45.0 and kp_e4 450001 disagree"):
        gains.load_file(str(f))


def test_the_boards_estimator_is_checked_before_sending(robot, tmp_path):
    ep, link, path = robot
    link.request(M.SET_CONFIG, (1, 1, 2, 100, 2, 450, 1023, 0))  # the tracking-loop estimator: tighter ki bound
    f = tune_file(tmp_path / "g.json", (45.0, 900.0, 8.0), (45.0, 375.0, 8.0))  # fine with ma, not with pll
    before = dict(ep.sim.node.gains_e4)
    with pytest.raises(DdrError, match=r"gains_l.ki must be at most 650 duty per rad with kp 45 and the pll estimator"):
        gains.main("push", path, f, link=link)
    assert ep.sim.node.gains_e4 == before


def test_push_refuses_an_armed_slave_and_sends_nothing(robot, tmp_path):
    ep, link, path = robot
    link.request(M.SET_MODE, (M.ARMED, 0))
    ep.advance(0.05)
    f = tune_file(tmp_path / "g.json", (50.0, 400.0, 8.0), (50.0, 400.0, 8.0))
    saves = ep.sim.fs.saves
    with pytest.raises(DdrError, match=r"^the slave is ARMED: it takes gains only while DISARMED \(nothing sent\)$"):
        gains.main("push", path, f, link=link)
    assert ep.sim.fs.saves == saves and ep.sim.node.gains_e4["l"] == [450000, 3750000, 80000]


def test_push_needs_a_file(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["gains", "push", "--port", "/dev/nonexistent-port"])
    assert exc.value.code == 2 and "required: FILE" in capsys.readouterr().err


def test_push_and_pull_over_localhost_tcp(tmp_path, capsys):
    ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")), tcp_port=0)
    ep.start()
    link = SerialLink(ep.tcp.url, ack_timeout_s=2.0, retries=1)
    try:
        f = tune_file(tmp_path / "g.json", (50.0, 400.0, 9.5), (50.0, 400.0, 9.5))
        assert gains.main("push", ep.tcp.url, f, link=link) == 0
        assert ep.sim.node.gains_e4 == {"l": [500000, 4000000, 95000], "r": [500000, 4000000, 95000]}
        assert gains.main("pull", ep.tcp.url, str(tmp_path / "back.json"), link=link) == 0
        assert gains.load_file(str(tmp_path / "back.json")) == ep.sim.node.gains_e4
    finally:
        link.close()
        ep.close()
