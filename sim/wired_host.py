# A host (or master) wired to a simulated slave in-process: a ddr.link.Peer on the simulated UART's host end.
# Tests and the fault campaign drive the slave through it, all in virtual time.
from ddr.link import Peer
from sim.slave_sim import SlaveSim


class SimHost:
    def __init__(self, **sim_kw):
        sim_kw.setdefault("link", True)
        self.sim = SlaveSim(**sim_kw)
        self.peer = Peer(clock=lambda: self.sim.t_us * 1e-6)

    @property
    def node(self):
        return self.sim.node

    def send(self, msg_id, values, ack=False):
        data = self.peer.frame(msg_id, values, ack)
        self.sim.host_write(data)
        return (self.peer.tx.seq - 1) & 0xFF

    def write(self, data):
        self.sim.host_write(data)

    def step(self, n=1):
        for _ in range(n):
            self.sim.step()
            self.peer.feed(self.sim.host_read())

    def run(self, seconds, every=None, each=None):
        """Step for `seconds` of virtual time; each(t_s) is called every `every` seconds (a master's refresh)."""
        end = self.sim.t_us + seconds * 1e6
        next_call = self.sim.t_us
        while self.sim.t_us < end:
            if each is not None and self.sim.t_us >= next_call:
                each(self.sim.t_us * 1e-6)
                next_call += every * 1e6
            self.step()

    def acks(self, msg_id):
        return [m for m in self.peer.inbox if m.name == "ACK" and m.values[0] == msg_id]

    def request(self, msg_id, values, ticks=30):
        """Send with ACK_REQ and step until its ACK arrives (at most `ticks` control ticks): the result, or None."""
        seq = self.send(msg_id, values, ack=True)
        for _ in range(ticks):
            self.step()
            for m in reversed(self.peer.inbox):
                if m.name == "ACK" and m.values[0] == msg_id and m.values[1] == seq:
                    return m.values[2]
        return None

    def wait_for(self, msg_id, ticks=30):
        """Step until a message of msg_id arrives (at most `ticks` control ticks); returns it or None."""
        n = len(self.peer.inbox)
        for _ in range(ticks):
            self.step()
            fresh = list(self.peer.inbox)[n:]
            for m in fresh:
                if m.msg_id == msg_id:
                    return m
        return None
