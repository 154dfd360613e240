# End to end: host code over pyserial and a real pty to the simulated slave, exactly as over /dev/ttyUSB0:
# set gains and read them back bit-exact, command speeds, read telemetry, cut the link, see the wheels stop.
import pytest

from common import messages as M
from ddr.link import LinkError, SerialLink
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim


@pytest.fixture
def robot(tmp_path):
    ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")))
    link = SerialLink(ep.start(), ack_timeout_s=2.0, retries=1)
    yield ep, link
    link.close()
    ep.close()


def telemetry_now(link, ep):
    """The telemetry the simulated slave sent last (its clock has stopped: advance() returned), once the reader
    thread has caught up with the pty."""
    t_ms = ep.sim.t_us / 1000.0 - 25.0  # TELEMETRY goes out every 20 ms
    msg = link.wait_for(lambda m: m.msg_id == M.TELEMETRY and m.values[0] >= t_ms, 10.0, past=True)
    assert msg is not None, "no telemetry from the simulated slave"
    return msg.fields()


def test_gains_commands_telemetry_and_failsafe_over_a_pty(robot):
    ep, link = robot
    gains = (2, 519001, 8650003, 299999)  # odd values: a float round trip would show
    assert link.request(M.SET_GAINS, gains).values[2] == M.OK
    for side in (0, 1):
        reply = link.request(M.GET_GAINS, (side,), reply_id=M.GAINS)
        assert reply.values == (side,) + gains[1:]

    link.request(M.SET_MODE, (M.ARMED, 0))
    for _ in range(4):  # 20 rad/s, refreshed every 100 ms as a master would
        link.send(M.SET_SPEED, (2000, -2000, 300))
        ep.advance(0.1)
    tlm = telemetry_now(link, ep)
    assert tlm["mode"] == M.ARMED
    assert tlm["w_l_crad_s"] > 1500 and tlm["w_r_crad_s"] < -1500
    assert tlm["duty_l"] > 0 > tlm["duty_r"]

    ep.advance(1.0)  # the host falls silent
    tlm = telemetry_now(link, ep)
    assert tlm["mode"] == M.FAILSAFE
    assert tlm["duty_l"] == 0 and tlm["duty_r"] == 0
    assert tlm["flags"] & M.FLAG_LINK_LOST
    assert abs(ep.sim.plants[0].omega) < 1.0  # and the wheel has actually stopped


def test_a_refused_request_is_one_clear_error(robot):
    ep, link = robot
    link.request(M.SET_MODE, (M.ARMED, 0))
    with pytest.raises(LinkError, match="SET_GAINS refused: BAD_STATE"):
        link.request(M.SET_GAINS, (0, 1, 1, 1))
