# The master's end of the slave link: commands out, telemetry and replies in, and the link's health.
#
# Everything the master sends goes out in its tick pass (the node calls send_*), at most one request awaiting an ACK
# at a time, retried on timeout. Received frames are handled as they arrive, in any pass: TELEMETRY (50 Hz) is the
# odometry's input and the link's pulse; a gap in its sequence numbers is counted. docs/protocol.md has the frames.
import struct

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):  # type: ignore[misc]
        return x

from common import frame
from common import messages as M

# Bytes read per pass, one at a time: the ESP8266's UART.any() says only 0 or 1, and readinto() asked for more than
# is waiting holds the loop for a 1 ms gap. The slave sends ~1,860 bytes a second (TELEMETRY's 35 at 50 Hz,
# HEARTBEAT's 16 at 5 Hz, LINK_STATS' 25 at 1 Hz); a master driving with the host link streaming runs only ~100
# passes a second at the pessimistic end of the CPU model, so 16 a pass (1,600 a second) let the UART's ring
# overflow: a third of the telemetry lost, and the robot stopped STUCK on a long path. 48 (~2 ms of reading at that
# end) keep up with three times the line. A pass that read fewer emptied the ring (node.py lets the OLED have it).
RX_BYTES_PER_PASS = const(48)
_RETRY_TICKS = const(5)  # an ACK not back within this many ticks: the request goes again
_TRIES = const(3)
# the three frames packed in place: their layouts from messages.FORMATS, copied as private consts (no module global
# each; test_master_link.py and test_robot.py decode what they pack with FORMATS)
_SET_SPEED_FMT = const("<hhH")
_HEARTBEAT_FMT = const("<IBBB")
_ESTOP_FMT = const("<B")

# request outcomes
PENDING = 0
ACKED = 1
REFUSED = 2
TIMED_OUT = 3


class SlaveLink:
    def __init__(self, uart, clock, on_telemetry, on_reboot):
        self.uart = uart
        self.clock = clock
        self._on_telemetry = on_telemetry  # f(count_l, count_r): the odometry's update
        self._on_reboot = on_reboot  # f(): the slave restarted (its counts begin again at 0)
        self.tx = M.Encoder()
        self.parser = frame.Parser(self._on_frame, M.SCHEMAS, M.UART_SIZES)
        self._one = bytearray(1)
        self._readinto = uart.readinto
        # the slave as last heard
        self.mode = -1  # -1: nothing heard yet
        self.flags = 0
        self.t_ms = 0  # the slave's clock in its last telemetry (ms since its boot)
        self.speed = [0.0, 0.0]  # rad/s, measured by the slave
        self.duty = [0, 0]
        self.last_err = 0
        self.config = None  # the slave's CONFIG values once asked
        self.gains = None  # the slave's GAINS values once asked (the host link relays them)
        self.heard_ms = clock.ticks_ms()  # last valid telemetry
        self.telemetry = 0
        self.frames_lost = 0  # frames from the slave missing by their sequence numbers
        self.reboots = 0  # the slave's clock went backwards: it restarted
        self._seq = -1
        # the request in flight
        self._req_id = 0  # 0: none
        self._req_vals = (0,)
        self._req_seq = -1
        self._req_wait = 0
        self._req_tries = 0
        self.req_state = ACKED
        self.req_result = M.OK
        self.ack_timeouts = 0

    # receiving ------------------------------------------------------------------------------------------------

    def receive(self, one_frame):
        """Read what the UART holds, up to RX_BYTES_PER_PASS bytes (or, with one_frame, up to the first whole frame),
        frames handled. Returns frame.pump's count: under RX_BYTES_PER_PASS, the UART's ring is empty now."""
        return self.parser.pump(self._readinto, self._one, RX_BYTES_PER_PASS, one_frame)

    def _on_frame(self, msg_id, seq, flags, body, n):
        # every frame from the slave shares one sequence space: a gap in it is a frame lost on the way
        if seq == self._seq:
            return  # a repeat of the frame just handled: nothing new in it
        if self._seq >= 0:
            self.frames_lost += (seq - self._seq - 1) & 0xFF
        self._seq = seq
        if msg_id == M.TELEMETRY:  # 50 Hz: read in place, no tuple (the payload starts at body[4])
            # fields read inline (a helper call costs the board about 25 us, and there are eleven): little-endian,
            # the i16s sign-extended by hand
            t_ms = body[4] | (body[5] << 8) | (body[6] << 16) | (body[7] << 24)  # 30 bits (the slave masks it)
            if t_ms < self.t_ms:
                self.reboots += 1
                if self._on_reboot is not None:
                    self._on_reboot()  # before these counts are integrated: they start again from 0
            self.t_ms = t_ms
            w = self.speed  # (the slave's ramped setpoints, body[8:12], are not needed here)
            v = body[12] | (body[13] << 8)
            w[0] = (v - 65536 if v & 0x8000 else v) * 0.01
            v = body[14] | (body[15] << 8)
            w[1] = (v - 65536 if v & 0x8000 else v) * 0.01
            hi = body[19]
            c_l = body[16] | (body[17] << 8) | (body[18] << 16) | ((hi - 256 if hi & 0x80 else hi) << 24)
            hi = body[23]
            c_r = body[20] | (body[21] << 8) | (body[22] << 16) | ((hi - 256 if hi & 0x80 else hi) << 24)
            d = self.duty
            v = body[24] | (body[25] << 8)
            d[0] = v - 65536 if v & 0x8000 else v
            v = body[26] | (body[27] << 8)
            d[1] = v - 65536 if v & 0x8000 else v
            self.mode = body[28]
            self.flags = body[29]
            self.heard_ms = self.clock.ticks_ms()
            self.telemetry += 1
            self._on_telemetry(c_l, c_r)
        elif msg_id == M.ACK:
            if self._req_id and body[4] == self._req_id and body[5] == self._req_seq:
                was = self._req_id
                self._req_id = 0
                result = body[6]
                self.req_result = result
                self.req_state = ACKED if result == M.OK else REFUSED
                if result == M.OK and was == M.SET_MODE:
                    self.mode = self._req_vals[0]  # the slave is in it now; its next telemetry will say so
        elif msg_id == M.HEARTBEAT:
            self.mode = body[8]
            self.last_err = body[10]
        elif msg_id == M.GAINS or msg_id == M.CONFIG:  # the answer to a read: it stands for the ACK
            if msg_id == M.GAINS:
                self.gains = M.unpack(msg_id, body)
            else:
                self.config = M.unpack(msg_id, body)
            if self._req_id == msg_id - 1:  # GET_GAINS, GET_CONFIG: each the id just below its answer's
                self._req_id = 0
                self.req_state = ACKED
                self.req_result = M.OK

    def age_ms(self):
        """ms since the last valid telemetry."""
        return self.clock.ticks_diff(self.clock.ticks_ms(), self.heard_ms)

    # sending (from the tick pass) -----------------------------------------------------------------------------

    def request(self, msg_id, values):
        """Send msg_id with an ACK asked for (GET_CONFIG: answered by CONFIG) at the next flush; replaces any
        request still in flight."""
        self._req_id = msg_id
        self._req_vals = values
        self._req_tries = 0
        self._req_wait = 0
        self.req_state = PENDING

    def busy(self):
        return self._req_id != 0

    def flush(self):
        """The request, if one is due (first try, or its ACK is late). Returns True if it sent a frame."""
        if not self._req_id:
            return False
        if self._req_wait > 0:
            self._req_wait -= 1
            return False
        if self._req_tries >= _TRIES:
            self._req_id = 0
            self.req_state = TIMED_OUT
            self.ack_timeouts += 1
            return False
        self._req_tries += 1
        self._req_wait = _RETRY_TICKS
        self._req_seq = self.tx.seq
        self.tx.send(self.uart, self._req_id, self._req_vals, frame.FLAG_ACK_REQ)
        return True

    def send_speed(self, left_crad, right_crad, ttl_ms):
        tx = self.tx
        struct.pack_into(_SET_SPEED_FMT, tx.payload, 0, left_crad, right_crad, ttl_ms)
        tx.send(self.uart, M.SET_SPEED, None, 0)

    def send_estop(self):
        tx = self.tx
        struct.pack_into(_ESTOP_FMT, tx.payload, 0, 0)
        tx.send(self.uart, M.ESTOP, None, 0)

    def send_heartbeat(self, uptime_ms, mode, status, last_err):
        tx = self.tx
        struct.pack_into(_HEARTBEAT_FMT, tx.payload, 0, uptime_ms & 0x3FFFFFFF, mode, status, last_err)
        tx.send(self.uart, M.HEARTBEAT, None, 0)
