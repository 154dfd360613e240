# The simulated robot driven through its master's host link, as a host program drives it: a client on an
# in-memory connection (sim/net.py) speaking ddr.link's frames, signed with the link key. `ddr bench` takes the
# master's CPU load with the link and the OLED running, and the time from losing the controller to still wheels.
from common import auth
from common import host_messages as H
from common import messages as M
from ddr.link import Peer
from sim.net import MemListener
from sim.robot_sim import RobotSim

KEY = bytes(range(32))  # the simulated robot's link key (any 32 bytes)
STILL_RAD_S = 0.5  # "still": both wheels below this (1.7 cm/s; below it the PI output sits in the dead-zone)


class Client:
    """A host on one connection of `robot` (a RobotSim on `listener`): Peer's frames, the connection's bytes."""

    def __init__(self, robot, listener, key=KEY):
        self.robot = robot
        self.sock = listener.connect()
        self.peer = Peer()
        if key is not None:
            self.peer.pad = auth.pads(key)
        robot.run(0.3)  # accepted, HELLO sent
        self.pump()
        if self.peer.nonce is None:
            raise RuntimeError("the simulated master sent no HELLO")

    def pump(self):
        self.peer.feed(self.sock.recv())

    def send(self, msg_id, values, sign=True, ack=True, run_s=0.1):
        self.sock.send(self.peer.frame(msg_id, values, ack=ack, sign=sign))
        self.robot.run(run_s)
        self.pump()

    def ack(self, msg_id, values, sign=True, run_s=0.1):
        """The result of one acknowledged command (None: no ACK came within run_s)."""
        seen = self.peer.received
        self.send(msg_id, values, sign=sign, run_s=run_s)
        fresh = list(self.peer.inbox)[seen - self.peer.received:] if self.peer.received > seen else []
        acks = [m for m in fresh if m.msg_id == M.ACK and m.values[0] == msg_id]
        return acks[-1].values[2] if acks else None

    def heartbeats(self, seconds, period=0.2):
        """The controller's signed heartbeats, one every `period` of simulated time."""
        for _ in range(round(seconds / period)):
            self.send(M.HEARTBEAT, (0, 0, 0, 0), ack=False, run_s=period)

    def of(self, msg_id):
        return [m for m in self.peer.inbox if m.msg_id == msg_id]


def robot(seed=0, cpu="central", oled=False, key=KEY, capacity=4096):
    """A RobotSim with its host link on a MemListener, booted to IDLE. Returns (robot, listener)."""
    listener = MemListener(capacity)
    r = RobotSim(listener=listener, key=key, seed=seed, cpu=cpu, oled=oled)
    r.run(0.6)
    return r, listener


def still(r):
    w = r.slave.true_speeds(r.slave.last_tick_us)
    return abs(w[0]) < STILL_RAD_S and abs(w[1]) < STILL_RAD_S


def seconds_until_still(r, limit_s):
    """Simulated seconds until both true wheel speeds are below STILL_RAD_S (None: not within limit_s)."""
    t0 = r.t_us
    done = []
    r.run(limit_s, until=lambda sim: still(sim) and not done.append(1))
    return (r.t_us - t0) * 1e-6 if done else None


def start_circle(r, listener, laps=1, radius_mm=500):
    """A client that arms the robot and sets it on a circle, under way after a second. Returns the client."""
    c = Client(r, listener)
    if c.ack(M.SET_MODE, (M.ARMED, 0)) != M.OK:
        raise RuntimeError("the simulated master refused to arm")
    r.run(0.2)
    if c.ack(H.CURVE, (0, laps, radius_mm, 0, 0)) != M.OK:
        raise RuntimeError("the simulated master refused the circle")
    c.heartbeats(1.0)
    return c


def master_load(cpu="central", oled=True, stream_hz=10, seconds=4.0):
    """The master's CPU while the robot drives 3 laps of a 0.5 m circle given over the host link, the client
    streaming POSE at stream_hz and sending its heartbeats: load percent, by path, overruns, the OLED's refreshes."""
    r, listener = robot(cpu=cpu, oled=oled)
    c = Client(r, listener)
    c.ack(H.STREAM, (stream_hz,))
    c.ack(M.SET_MODE, (M.ARMED, 0))
    r.run(0.2)
    c.ack(H.CURVE, (0, 3, 500, 0, 0))
    c.heartbeats(0.4)
    r.master.cpu_reset()
    overruns = r.node.overruns
    refreshes = r.node.oled.refreshes if r.node.oled is not None else 0
    c.heartbeats(seconds)
    rep = r.master.cpu_report()
    if r.node.mode != 3:  # RUNNING all along
        raise RuntimeError("the simulated robot stopped driving (mode %d, fault %d)" % (r.node.mode, r.node.fault))
    return {"load_percent": rep["load_percent"], "by_path_percent": rep["by_path_percent"],
            "overruns": r.node.overruns - overruns, "tick_late_max_ms": rep["tick_late_max_us"] * 1e-3,
            "tick_late_mean_ms": rep["tick_late_mean_us"] * 1e-3, "ticks_late_over_8ms": rep["ticks_late_over_8ms"],
            "oled_refreshes_per_s": ((r.node.oled.refreshes - refreshes) / seconds) if r.node.oled else 0.0}


def stop_times(seeds=range(5)):
    """Seconds from losing the controller mid-circle to still wheels: its connection closed, and it falling
    silent (no more heartbeats: the master's host_timeout_ms, then braking). The worst over `seeds`."""
    out = {}
    for how in ("closed", "silent"):
        worst = 0.0
        for seed in seeds:
            r, listener = robot(seed=seed)
            c = start_circle(r, listener)
            if how == "closed":
                c.sock.close()
            t = seconds_until_still(r, 3.0)
            if t is None:
                raise RuntimeError("the robot did not stop after its controller was lost (%s)" % how)
            worst = max(worst, t)
        out[how] = worst
    return out
