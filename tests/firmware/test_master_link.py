# The master's end of the slave link: TELEMETRY decoded in place, frames lost counted in the slave's one sequence
# space, a slave reboot seen, and a request's ACK, refusal, retries and time-out.
from common import frame
from common import messages as M
from master import slave_link as L
from sim.hal import SimClock


class Wire:
    """Both directions of the UART: queued bytes come out of readinto one call at a time; writes are parsed."""

    def __init__(self):
        self.rx = bytearray()
        self.at = 0
        self.sent = []  # (msg_id, seq, flags, values) of every frame the link wrote
        self._parser = frame.Parser(self._got, M.SCHEMAS, M.SIZES)

    def _got(self, msg_id, seq, flags, body, n):
        self.sent.append((msg_id, seq, flags, M.unpack(msg_id, body)))

    def queue(self, data):
        self.rx += bytes(data)

    def readinto(self, buf, nbytes=None):
        if self.at >= len(self.rx):
            return None
        buf[0] = self.rx[self.at]
        self.at += 1
        return 1

    def write(self, data, n=None):  # (the board's UART.write(buf[, max_len]))
        data = bytes(data if n is None else data[:n])
        self._parser.feed(data)
        return len(data)


class Slave:
    def __init__(self, wire):
        self.wire = wire
        self.tx = M.Encoder()  # one sequence space for everything it sends, as slave/node.py has it

    def send(self, msg_id, values, deliver=True):
        wire = bytes(self.tx.encode(msg_id, values))
        if deliver:
            self.wire.queue(wire)

    def telemetry(self, t_ms, counts=(0, 0), deliver=True, mode=M.ARMED):
        self.send(M.TELEMETRY, (t_ms, 1234, -567, 1200, -560, counts[0], counts[1], 300, -900, mode, 0x08), deliver)


def link():
    wire = Wire()
    got = []
    clock = SimClock(0)
    lk = L.SlaveLink(wire, clock, lambda c_l, c_r: got.append((c_l, c_r)), None)
    return lk, wire, Slave(wire), got, clock


def drain(lk):
    while lk.receive(True):
        pass


def test_telemetry_is_decoded_and_handed_on():
    lk, wire, slave, got, clock = link()
    assert lk.mode == -1 and lk.telemetry == 0
    clock.advance_to(40000)
    slave.telemetry(1000, (-100000, 70000))  # counts beyond 16 bits, both signs
    drain(lk)
    assert lk.telemetry == 1 and got == [(-100000, 70000)]
    assert abs(lk.speed[0] - 12.0) < 1e-9 and abs(lk.speed[1] + 5.6) < 1e-9
    assert lk.duty == [300, -900] and lk.mode == M.ARMED and lk.flags == 0x08 and lk.t_ms == 1000
    assert lk.heard_ms == 40 and lk.age_ms() == 0
    clock.advance_to(290000)
    assert lk.age_ms() == 250


def test_frames_lost_counts_only_frames_that_did_not_arrive():
    lk, wire, slave, got, clock = link()
    slave.telemetry(0)
    slave.send(M.ACK, (M.SET_MODE, 3, M.OK))  # the slave's other frames share the sequence: not a loss
    slave.send(M.HEARTBEAT, (5, M.ARMED, 0, 0))
    slave.telemetry(20)
    drain(lk)
    assert lk.telemetry == 2 and lk.frames_lost == 0
    slave.telemetry(40, deliver=False)  # lost on the line
    slave.send(M.HEARTBEAT, (45, M.ARMED, 0, 0), deliver=False)
    slave.telemetry(60)
    drain(lk)
    assert lk.telemetry == 3 and lk.frames_lost == 2


def test_a_slave_clock_that_goes_back_is_a_reboot():
    lk, wire, slave, got, clock = link()
    slave.telemetry(5000)
    slave.telemetry(5020)
    drain(lk)
    assert lk.reboots == 0
    slave.telemetry(30)  # a new boot: its clock starts again
    drain(lk)
    assert lk.reboots == 1


def test_a_reboot_resyncs_before_its_counts_are_used():
    wire = Wire()
    events = []
    lk = L.SlaveLink(wire, SimClock(0), lambda c_l, c_r: events.append(("counts", c_l)),
                     lambda: events.append(("reboot",)))
    slave = Slave(wire)
    slave.telemetry(5000, (900, 900))
    slave.telemetry(30, (0, 0))  # rebooted: its counts start again at 0
    drain(lk)
    assert events == [("counts", 900), ("reboot",), ("counts", 0)]


def test_a_duplicated_frame_is_neither_lost_nor_handled_twice():
    lk, wire, slave, got, clock = link()
    slave.telemetry(0)
    frame_bytes = bytes(slave.tx.encode(M.TELEMETRY, (20, 0, 0, 0, 0, 5, 5, 0, 0, M.ARMED, 0)))
    wire.queue(frame_bytes)
    wire.queue(frame_bytes)  # the line delivered it twice
    slave.telemetry(40)
    drain(lk)
    assert lk.telemetry == 3 and lk.frames_lost == 0  # the repeat was dropped


def test_heartbeat_and_error_frames():
    lk, wire, slave, got, clock = link()
    slave.send(M.HEARTBEAT, (5, M.FAILSAFE, 0, 9))
    slave.send(M.ERROR, (4, 0, 0))
    drain(lk)
    assert lk.mode == M.FAILSAFE and lk.last_err == 9  # (ERROR frames are the host's to read: the master ignores them)
    assert lk.telemetry == 0 and got == []  # only telemetry is the odometry's input


def test_a_request_is_acknowledged_by_its_own_seq():
    lk, wire, slave, got, clock = link()
    assert not lk.busy() and lk.req_state == L.ACKED
    lk.request(M.SET_MODE, (M.ARMED, 0))
    assert lk.busy() and lk.req_state == L.PENDING
    assert lk.flush()
    msg_id, seq, flags, values = wire.sent[-1]
    assert msg_id == M.SET_MODE and flags & frame.FLAG_ACK_REQ and values == (M.ARMED, 0)
    slave.send(M.ACK, (M.SET_MODE, (seq + 1) & 0xFF, M.OK))  # another frame's ACK: not this one
    drain(lk)
    assert lk.busy() and lk.req_state == L.PENDING
    slave.send(M.ACK, (M.SET_MODE, seq, M.OK))
    drain(lk)
    assert not lk.busy() and lk.req_state == L.ACKED and lk.mode == M.ARMED


def test_a_refusal_is_reported():
    lk, wire, slave, got, clock = link()
    lk.request(M.SET_MODE, (M.ARMED, 0))
    lk.flush()
    slave.send(M.ACK, (M.SET_MODE, wire.sent[-1][1], M.BAD_STATE))
    drain(lk)
    assert lk.req_state == L.REFUSED and lk.req_result == M.BAD_STATE and not lk.busy()


def test_an_unanswered_request_is_retried_then_times_out():
    lk, wire, slave, got, clock = link()
    lk.request(M.SET_MODE, (M.DISARMED, 1))
    sent = []
    for tick in range(30):
        if lk.flush():
            sent.append(tick)
    assert sent == [0, 6, 12]  # three tries, five ticks of waiting after each
    seqs = [s for i, s, f, v in wire.sent]
    assert len(set(seqs)) == 3  # each try with a fresh seq
    assert lk.req_state == L.TIMED_OUT and lk.ack_timeouts == 1 and not lk.busy()


def test_get_config_is_answered_by_config():
    lk, wire, slave, got, clock = link()
    lk.request(M.GET_CONFIG, (0,))
    lk.flush()
    slave.send(M.CONFIG, (2, 1, 0, 1, 0, 100, 300, 500))
    drain(lk)
    assert lk.config == (2, 1, 0, 1, 0, 100, 300, 500) and lk.req_state == L.ACKED and not lk.busy()


def test_speed_and_heartbeat_frames():
    lk, wire, slave, got, clock = link()
    lk.send_speed(1500, -1500, 100)
    lk.send_heartbeat((1 << 30) + 7, 3, 2, 0)  # uptime masked to 30 bits
    assert [(i, v) for i, s, f, v in wire.sent] == [(M.SET_SPEED, (1500, -1500, 100)), (M.HEARTBEAT, (7, 3, 2, 0))]
    assert wire.sent[1][1] == (wire.sent[0][1] + 1) & 0xFF


def test_each_read_request_is_the_id_just_below_its_answer():
    # SlaveLink takes a GAINS or CONFIG as the answer to the GET_* in flight by this (master/slave_link.py)
    assert (M.GET_GAINS, M.GET_CONFIG) == (M.GAINS - 1, M.CONFIG - 1)
