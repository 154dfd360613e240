# Fixtures the host-tool tests share.
import pytest

from ddr.link import SerialLink
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim


@pytest.fixture
def pty_slave(tmp_path):
    """make(**sim): the stepped simulated slave (SlaveSim options) on a real pty and a SerialLink to it, as
    (endpoint, link, pty path); both closed after the test (the endpoint unless the test unplugged it)."""
    made = []

    def make(**sim):
        ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json"), **sim))
        path = ep.start()
        link = SerialLink(path, ack_timeout_s=2.0, retries=1)
        made.append((ep, link))
        return ep, link, path

    yield make
    for ep, link in made:
        link.close()
        if not getattr(ep, "unplugged", False):
            ep.close()
