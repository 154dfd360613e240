# End to end over real TCP: `ddr sim serve --robot` as a separate process, ddr.link.RobotLink (pyserial's
# socket:// transport) as the host: authenticate, arm, send a path, watch telemetry, see the robot arrive; then the
# controlling client vanishes mid-path and an observer sees the wheels stop. The robot runs in real time, so the
# waits here are on telemetry (bounded), never sleeps.
import os
import re
import subprocess
import sys

import pytest

from common import host_messages as H
from common import messages as M
from ddr.link import LinkError, RobotLink, load_key
from master import node as mnode

DDR = os.path.join(os.path.dirname(sys.executable), "ddr")


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    store = tmp_path_factory.mktemp("serve") / "slave.json"
    p = subprocess.Popen([DDR, "sim", "serve", "--robot", "--tcp", "0", "--store", str(store)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    m = re.search(r"master (socket://127\.0\.0\.1:\d+)\s+key (\S+)", line)
    assert m, "first line: %r %s" % (line, p.stderr.read() if p.poll() is not None else "")
    yield m.group(1), m.group(2)
    p.terminate()
    p.wait(timeout=10)


def pose_when(link, pred, timeout_s):
    msg = link.wait_for(lambda m: m.msg_id == H.POSE and pred(m.fields()), timeout_s)
    assert msg is not None, "no such telemetry within %g s (last: %s)" % (
        timeout_s, link.latest.get(H.POSE) and link.latest[H.POSE].fields())
    return msg.fields()


def test_a_host_drives_the_served_robot_over_tcp_and_losing_it_stops_the_robot(served):
    url, key_file = served
    key = load_key(key_file)
    keyless = RobotLink(url)
    with pytest.raises(LinkError, match="needs the link key"):
        keyless.arm()
    keyless.close()
    link = RobotLink(url, key=key)
    try:
        assert link.robot_has_key
        link.stream(10)
        stats = link.wait_for(lambda m: m.msg_id == H.HOST_STATS, 3.0)
        assert stats is not None and stats.fields()["controlled"] == 0  # reading with the key takes no control
        link.arm()
        pose_when(link, lambda f: f["mode"] == mnode.ARMED, 5.0)
        link.follow([(0.0, 0.0), (0.4, 0.0), (0.4, 0.3)], "path")
        pose_when(link, lambda f: f["mode"] == mnode.RUNNING, 5.0)
        end = pose_when(link, lambda f: f["mode"] == mnode.ARMED, 20.0)
        assert abs(end["x_mm"] - 400) < 15 and abs(end["y_mm"] - 300) < 15, end
        assert link.latest[H.HOST_STATS].fields()["controlled"] == 1
        link.follow([(0.4, 0.3), (0.1, 0.3)], "path")
        pose_when(link, lambda f: f["mode"] == mnode.RUNNING, 5.0)
        link.stop()  # stopped before its end: wait_done says so rather than "arrived"
        with pytest.raises(LinkError, match="stopped before its end"):
            link.wait_done(10.0)
        link.curve("circle", 0.5)
        pose_when(link, lambda f: f["mode"] == mnode.RUNNING and abs(f["w_l_crad_s"]) > 1000, 10.0)
    finally:
        link.close()  # the controller is gone mid-circle
    observer = RobotLink(url)  # no key: read-only
    try:
        observer.stream(10)
        still = pose_when(observer, lambda f: abs(f["w_l_crad_s"]) < 50 and abs(f["w_r_crad_s"]) < 50, 5.0)
        assert still["leg"] == 0 and still["legs"] == 0  # the goal is gone: nothing resumes
        pose_when(observer, lambda f: f["mode"] == mnode.IDLE, 5.0)  # and the slave disarmed
        with pytest.raises(LinkError, match="needs the link key"):
            observer.arm()
    finally:
        observer.close()
