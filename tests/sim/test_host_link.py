# The master's host link in the whole simulated robot, over in-memory connections (sim/net.py): authentication
# (bad MAC, stale counter, wrong nonce, replay, reorder: refused, counted, harmless; STOP and ESTOP unauthenticated:
# accepted), one controller, relayed gains, path upload, telemetry, and the robot stopping when its controller goes.
import pytest

from common import auth
from common import host_messages as H
from common import messages as M
from ddr import netrun
from ddr.link import path_crc
from ddr.netrun import KEY, Client, start_circle
from master import node as mnode
from sim.net import MemListener
from sim.robot_sim import RobotSim



@pytest.fixture
def robot():
    r, listener = netrun.robot()
    assert r.node.mode == mnode.IDLE
    return r, listener


def host(r):
    return r.master.host


def test_hello_gives_a_fresh_nonce_per_connection_and_says_there_is_a_key(robot):
    r, lst = robot
    a, b = Client(r, lst), Client(r, lst)
    ha, hb = a.of(H.HELLO)[0].fields(), b.of(H.HELLO)[0].fields()
    assert ha["has_key"] == 1 and ha["max_rate_hz"] == 20
    assert a.peer.nonce != b.peer.nonce


def test_unauthenticated_frames_may_only_stop_or_read(robot):
    r, lst = robot
    c = Client(r, lst)
    assert c.ack(M.SET_MODE, (M.ARMED, 0), sign=False) == H.AUTH
    assert c.ack(H.GOTO, (500, 0, 0, 0), sign=False) == H.AUTH
    assert c.ack(M.SET_GAINS, (2, 1, 1, 1), sign=False) == H.AUTH
    assert r.node.mode == mnode.IDLE and host(r).no_auth == 3
    assert c.ack(H.STREAM, (5,), sign=False) == M.OK  # reading is open to all
    assert c.ack(H.STOP, (0,), sign=False) == M.OK
    assert c.ack(M.ESTOP, (0,), sign=False) == M.OK
    r.run(0.2)
    assert r.node.mode == mnode.ESTOP and r.slave.node.mode == M.ESTOPPED


def forged(c, msg_id, values, **change):
    """A signed frame with one thing wrong: key, nonce or counter."""
    p = c.peer
    pad, nonce, counter = p.pad, p.nonce, p.counter
    try:
        if "key" in change:
            p.pad = auth.pads(change["key"])
        if "nonce" in change:
            p.nonce = change["nonce"]
        if "counter" in change:
            p.counter = change["counter"] - 1
        return p.frame(msg_id, values, ack=True, sign=True)
    finally:
        p.pad, p.nonce = pad, nonce
        p.counter = counter if "counter" in change else p.counter


@pytest.mark.parametrize("case", ["bad_mac", "wrong_nonce", "stale", "replay", "reorder"])
def test_each_forgery_is_refused_counted_and_leaves_the_next_good_frame_working(robot, case):
    r, lst = robot
    c = Client(r, lst)
    h = host(r)
    if case == "bad_mac":
        bad = forged(c, M.SET_MODE, (M.ARMED, 0), key=bytes(32))
    elif case == "wrong_nonce":
        other = Client(r, lst)
        bad = forged(c, M.SET_MODE, (M.ARMED, 0), nonce=other.peer.nonce)
    elif case == "stale":
        assert c.ack(M.HEARTBEAT, (0, 0, 0, 0)) == M.OK  # counter 1 accepted
        bad = forged(c, M.SET_MODE, (M.ARMED, 0), counter=1)
    elif case == "replay":  # an earlier frame's bytes again, after another frame went by
        assert c.ack(H.STREAM, (0,)) == M.OK
        first = c.peer.frame(M.SET_MODE, (M.DISARMED, 0), ack=True, sign=True)
        c.sock.send(first)
        r.run(0.1)
        assert c.ack(M.HEARTBEAT, (0, 0, 0, 0)) == M.OK
        bad = first
    else:  # reorder: a frame signed before another, delivered after it
        early = c.peer.frame(M.SET_MODE, (M.ARMED, 0), ack=True, sign=True)
        assert c.ack(M.HEARTBEAT, (0, 0, 0, 0)) == M.OK
        bad = early
    before = (h.bad_mac, h.stale)
    seen = c.peer.received
    c.sock.send(bad)
    r.run(0.1)
    c.pump()
    acks = [m.values for m in list(c.peer.inbox)[seen - c.peer.received:] if m.msg_id == M.ACK]
    assert acks and acks[-1][2] == H.AUTH
    want = (before[0] + 1, before[1]) if case in ("bad_mac", "wrong_nonce") else (before[0], before[1] + 1)
    assert (h.bad_mac, h.stale) == want
    assert r.node.mode == mnode.IDLE  # nothing armed
    assert c.ack(M.SET_MODE, (M.ARMED, 0)) == M.OK  # and the next good frame works
    r.run(0.2)
    assert r.node.mode == mnode.ARMED


def test_a_board_without_a_key_is_read_only_and_says_so():
    lst = MemListener()
    r = RobotSim(listener=lst, key=None)
    r.run(0.6)
    c = Client(r, lst)
    assert c.of(H.HELLO)[0].fields()["has_key"] == 0
    assert c.ack(M.SET_MODE, (M.ARMED, 0)) == H.AUTH
    assert r.master.host.no_auth == 1 and r.node.mode == mnode.IDLE
    assert c.ack(M.ESTOP, (0,), sign=False) == M.OK


def test_one_controller_at_a_time_and_anyone_may_stop_it(robot):
    r, lst = robot
    a, b = Client(r, lst), Client(r, lst)
    assert a.ack(M.SET_MODE, (M.ARMED, 0)) == M.OK
    r.run(0.2)
    assert b.ack(H.GOTO, (500, 0, 0, 0)) == H.BUSY  # b holds the key too, but a has control
    assert a.ack(H.GOTO, (500, 0, 0, 0)) == M.OK
    a.heartbeats(0.4)
    assert r.node.mode == mnode.RUNNING
    assert b.ack(H.STOP, (0,), sign=False) == M.OK
    assert r.node.mode == mnode.ARMED and r.node.goal is None
    third = lst.connect()
    a.heartbeats(0.4)
    # two connections at most: the newcomer takes the place of the observer, never of the controller
    assert not third.closed and b.sock.closed and r.master.host.controller is not None


def upload(c, pts, kind=2, crc=None):
    assert c.ack(H.PATH_BEGIN, (len(pts), kind)) == M.OK
    for i in range(0, len(pts), 3):
        chunk = pts[i:i + 3]
        flat = [v for p in chunk for v in p] + [0] * (6 - 2 * len(chunk))
        assert c.ack(H.PATH_POINTS, (i, len(chunk), *flat)) == M.OK
    return c.ack(H.PATH_GO, (len(pts), path_crc(pts) if crc is None else crc))


def test_a_path_is_checked_before_it_moves_and_then_driven_to_its_end(robot):
    r, lst = robot
    c = Client(r, lst)
    pts = [(0, 0), (400, 0), (400, 300), (700, 300)]
    assert upload(c, pts) == M.BAD_STATE  # not armed yet
    assert c.ack(M.SET_MODE, (M.ARMED, 0)) == M.OK
    r.run(0.2)
    assert upload(c, pts, crc=path_crc(pts) ^ 1) == M.BAD_ARG  # not what was sent: refused, nothing moves
    assert c.ack(H.PATH_BEGIN, (4, 2)) == M.OK
    assert c.ack(H.PATH_POINTS, (3, 1, 1, 1, 0, 0, 0, 0)) == M.BAD_ARG  # a chunk out of order
    assert r.node.mode == mnode.ARMED
    assert c.ack(H.STREAM, (10,)) == M.OK
    assert upload(c, pts) == M.OK
    for _ in range(40):
        c.heartbeats(0.2)
        if r.node.mode == mnode.ARMED:
            break
    assert r.node.goals_done == 1
    assert abs(r.x - 0.7) < 0.02 and abs(r.y - 0.3) < 0.02
    c.heartbeats(0.2)  # (a POSE sent since the goal ended: the stream is 10 Hz)
    poses = c.of(H.POSE)
    last = poses[-1].fields()
    assert abs(last["x_mm"] - 700) < 20 and last["mode"] == mnode.ARMED
    assert last["goals_done"] == 1 and poses[0].fields()["goals_done"] == 0  # reached, not stopped
    stats = c.of(H.HOST_STATS)[-1].fields()
    assert stats["clients"] == 1 and stats["controlled"] == 1 and stats["bad_mac"] == 0


def test_streams_share_a_budget_and_arrive_at_their_rate(robot):
    r, lst = robot
    a, b = Client(r, lst), Client(r, lst)
    assert a.ack(H.STREAM, (15,), sign=False) == M.BAD_ARG  # not in control: at most 10 Hz
    assert a.ack(M.HEARTBEAT, (0, 0, 0, 0)) == M.OK  # a signed frame: a takes control
    assert a.ack(H.STREAM, (15,), sign=False) == M.OK
    assert b.ack(H.STREAM, (10,), sign=False) == M.BAD_ARG  # 25 > 20 Hz together
    assert b.ack(H.STREAM, (5,), sign=False) == M.OK
    a.pump()
    n0 = len(a.of(H.POSE)), len(b.of(H.POSE))
    a.heartbeats(2.0)
    b.pump()
    assert abs(len(a.of(H.POSE)) - n0[0] - 30) <= 2 and abs(len(b.of(H.POSE)) - n0[1] - 10) <= 2


def test_a_keyless_observer_cannot_take_the_whole_stream_budget(robot):
    r, lst = robot
    observer, controller = Client(r, lst, key=None), Client(r, lst)
    assert observer.ack(H.STREAM, (20,), sign=False) == M.BAD_ARG
    assert observer.ack(H.STREAM, (10,), sign=False) == M.OK
    assert controller.ack(H.STREAM, (10,), sign=False) == M.OK  # the other 10 Hz are still there


def test_two_silent_connections_cannot_lock_out_a_third_that_must_stop_the_robot(robot):
    r, lst = robot
    c = start_circle(r, lst)
    squatters = [lst.connect(), lst.connect()]  # connect and say nothing
    c.heartbeats(0.6)
    h = r.master.host
    newcomer = Client(r, lst, key=None)  # the longest-silent observer made room
    assert newcomer.peer.nonce is not None and h.kicked >= 1
    assert newcomer.ack(H.STOP, (0,), sign=False) == M.OK
    assert r.node.mode == mnode.ARMED and r.node.goal is None
    c.heartbeats(6.0)  # and silent observers are closed after 5 s
    assert all(s.closed for s in squatters)
    assert h.controller is not None  # the controller, heard all along, keeps its slot


def test_a_peer_flooding_refused_frames_is_cut_off_before_it_costs_the_loop(robot):
    r, lst = robot
    c = start_circle(r, lst, laps=3)
    c.send(M.HEARTBEAT, (0, 0, 0, 0), ack=False, run_s=0.001)  # (fresh: a client's connecting takes 0.3 s)
    flood = Client(r, lst, key=None)
    h = r.master.host
    for _ in range(40):  # unsigned GOTOs: each refused (AUTH) and answered
        flood.sock.send(flood.peer.frame(H.GOTO, (0, 0, 0, 0), ack=True, sign=False))
    c.heartbeats(1.0)
    assert flood.sock.closed and h.kicked == 1
    assert r.node.mode == mnode.RUNNING and r.node.overruns == 0
    c.send(M.HEARTBEAT, (0, 0, 0, 0), ack=False, run_s=0.001)
    garbage = Client(r, lst, key=None)
    garbage.sock.send(b"\x05\x11\x22\x33\x44\x00" * 100)  # short frames that fail their checks
    c.heartbeats(1.0)
    assert garbage.sock.closed and r.node.mode == mnode.RUNNING


def test_a_controller_that_leaves_while_its_arm_is_in_flight_leaves_it_disarmed(robot):
    r, lst = robot
    c = Client(r, lst)
    c.sock.send(c.peer.frame(M.SET_MODE, (M.ARMED, 0), ack=True, sign=True))
    r.run(0.045)  # the arm accepted, its SET_MODE not yet answered by the slave
    c.sock.close()
    r.run(1.0)
    assert r.node.mode == mnode.IDLE and r.slave.node.mode == M.DISARMED


def test_the_last_controllers_leaving_does_not_disarm_the_next_one(robot):
    r, lst = robot
    a = start_circle(r, lst)
    b = Client(r, lst)  # connected already (it takes 0.3 s): it acts as soon as a has gone
    a.heartbeats(0.2)
    a.sock.close()
    r.run(0.05)  # lost, the wheels still turning
    assert r.node.mode == mnode.ARMED and not netrun.still(r)  # braking: armed, nobody in control
    assert b.ack(H.GOTO, (int(r.node.pose()[0] * 1000) + 300, int(r.node.pose()[1] * 1000), 0, 0)) == M.OK
    b.heartbeats(3.0)
    assert r.node.mode == mnode.ARMED and r.node.goals_done >= 1  # reached and still armed: b's robot


def test_gains_and_configuration_are_relayed_to_the_slave_bit_exact(robot):
    r, lst = robot
    c = Client(r, lst)
    gains = (2, 449999, 3750001, 80003)
    assert c.ack(M.SET_GAINS, gains, run_s=0.3) == M.OK
    for side in (0, 1):
        c.send(M.GET_GAINS, (side,), sign=False, run_s=0.3)
        assert c.of(M.GAINS)[-1].values == (side,) + gains[1:]
    assert r.slave.node.gains_e4["l"] == list(gains[1:]) or tuple(r.slave.node.gains_e4["l"]) == gains[1:]
    c.send(M.GET_CONFIG, (0,), sign=False, run_s=0.3)
    assert c.of(M.CONFIG)
    assert c.ack(M.SET_MODE, (M.ARMED, 0)) == M.OK
    r.run(0.2)
    assert c.ack(M.SET_GAINS, gains) == M.BAD_STATE  # the slave takes gains only disarmed


def test_the_controller_closing_its_connection_stops_the_robot_and_nothing_resumes(robot):
    r, lst = robot
    c = start_circle(r, lst)
    assert r.node.mode == mnode.RUNNING and not netrun.still(r)  # under way
    c.sock.close()
    t = netrun.seconds_until_still(r, 2.0)
    assert t is not None and t < 0.4, t  # measured 0.31-0.32 s over 5 seeds
    r.run(1.0)
    assert r.node.goal is None and r.node.mode == mnode.IDLE  # stopped, then disarmed once still
    d = Client(r, lst)  # a new connection: nothing comes back by itself
    d.heartbeats(1.0)
    assert r.node.mode == mnode.IDLE and r.master.host.lost_controller == 1


def test_a_silent_controller_is_lost_after_its_timeout(robot):
    r, lst = robot
    start_circle(r, lst)
    assert r.node.mode == mnode.RUNNING and not netrun.still(r)
    t = netrun.seconds_until_still(r, 3.0)  # no more heartbeats: 0.5 s, then the wheels brake
    assert t is not None and 0.4 <= t < 0.8, t  # 0.60-0.64 s: 0.5 s less the last heartbeat's 0.2 s, then 0.3 s
    assert r.node.goal is None


def test_a_client_that_reads_nothing_costs_the_robot_nothing():
    lst = MemListener(capacity=64)  # its socket takes 64 bytes and then no more
    r = RobotSim(listener=lst, key=KEY)
    r.run(0.6)
    c = Client(r, lst)
    c.sock.send(c.peer.frame(H.STREAM, (10,), ack=False, sign=False))
    r.run(2.0)
    h = r.master.host
    assert h.dropped > 15 and r.node.mode == mnode.IDLE and r.master.node.overruns == 0


def test_a_client_that_asks_gets_its_hello_again_with_the_same_nonce(robot):
    r, lst = robot
    c = Client(r, lst)
    nonce = c.peer.nonce
    c.send(H.HELLO, (0, 0, 0, 0, 0), sign=False, ack=False)
    hellos = c.of(H.HELLO)
    assert len(hellos) == 2 and hellos[0].values == hellos[1].values and c.peer.nonce == nonce
    assert c.ack(M.SET_MODE, (M.ARMED, 0)) == M.OK  # the counter carried on: nothing refused as stale


def test_at_the_pessimistic_end_the_master_streaming_to_its_host_keeps_the_slaves_telemetry():
    # ~100 passes a second while it drives and streams: 16 bytes a pass read less than the slave sends, the UART's
    # ring overflowed and a third of the TELEMETRY was lost (slave_link.RX_BYTES_PER_PASS). At that end a frame a
    # second may still go (the passes that hold the UART longest: docs/host-link.md)
    r, lst = netrun.robot(cpu="pessimistic", oled=True)
    c = start_circle(r, lst, laps=3)
    assert c.ack(H.STREAM, (10,)) == M.OK
    link, uart = r.node.link, r.master.uart
    lost, overruns, frames = link.frames_lost, uart.overruns, link.telemetry
    c.heartbeats(2.0)
    assert r.node.mode == mnode.RUNNING and r.node.overruns == 0
    assert link.frames_lost - lost <= 2 and link.telemetry - frames >= 96, (link.frames_lost - lost, uart.overruns)
