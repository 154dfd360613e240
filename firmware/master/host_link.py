# The master's host link: TCP clients (Wi-Fi on the board, localhost in the simulator) speaking the shared protocol,
# authenticated (common/auth.py), with one controlling client, a telemetry stream per client, and the commands
# turned into the node's goals and modes. docs/host-link.md has the rules and the costs.
#
# Rules. A client gets HELLO (its nonce, whether this board has a key) on connecting. Frames that move the robot or
# change gains, configuration or mode must be authenticated; the first client to send one takes control, and while
# it holds it the others' are refused (BUSY). Anyone may stop the robot (STOP, ESTOP), read status and choose its
# own telemetry rate. The controller is lost when its connection closes or no authenticated frame came for
# host_timeout_ms: the goal is dropped and the wheels brought to zero (then the slave disarmed), and nothing
# resumes on a reconnect.
# The sockets are the board's non-blocking lwIP streams: readinto() gives None (nothing), 0 (closed) or a count;
# write() gives the count taken or None. Frames nobody takes are dropped and counted, never queued.
import struct
from array import array

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):  # type: ignore[misc]
        return x

from common import auth, frame
from common import host_messages as H
from common import messages as M
from master import paths

_MAX_CLIENTS = const(2)
_MAX_RATE_HZ = const(20)  # telemetry frames per second, all clients together (docs/host-link.md: the CPU budget)
_RX_CHUNK = const(64)  # bytes read per client per poll
_READ_MS = const(40)  # sockets read at most this often (a read costs about 1 ms even when empty)
_STARVE_MS = const(100)  # and at least this often, even in a pass with little time before the tick
_ACCEPT_MS = const(250)  # new connections looked for this often
_HEARTBEAT_MS = const(500)  # HEARTBEAT to every client (a host calls the robot lost after 1 s without)
_STATS_MS = const(1000)  # HOST_STATS to every streaming client
_STILL_RAD_S = 0.5  # after losing its controller the slave is disarmed once both wheels are below this
_IDLE_MS = const(5000)  # a client that is not in control and sends no valid frame this long is closed (RobotLink
# sends a heartbeat every second); a full house also closes its longest-silent such client for a newcomer
_STRIKES = const(5)  # frames refused (or rejected by the parser) in one second that close a client's connection
_OBSERVER_HZ = const(10)  # the most a client not in control may stream: the rest is kept for the controller
# kinds of PATH_BEGIN
_POINTS_STOP = const(0)
_POINTS_PASS = const(1)
_PATH_STOP = const(2)
_PATH_ROUND = const(3)
# kinds of CURVE
_CIRCLE = const(0)
_LEMNISCATE = const(1)
_ZIGZAG = const(2)
_POSE_FMT = H.FORMATS[H.POSE]
_HB_FMT = M.FORMATS[M.HEARTBEAT]
_STATS_FMT = H.FORMATS[H.HOST_STATS]
_ACK_FMT = M.FORMATS[M.ACK]


class _Client:
    def __init__(self, link, sock, pad, nonce):
        self.sock = sock
        self.link = link
        self.ver = auth.Verifier(pad, nonce)
        self.tx = M.Encoder()
        self.parser = frame.Parser(self._on_frame, M.SCHEMAS, M.SIZES, True)
        self.rate_hz = 0
        self.period_ms = 0
        self.next_ms = 0
        self.last_auth_ms = 0
        self.last_rx_ms = link.clock.ticks_ms()  # last valid frame
        self.strikes = 0  # refusals and parser rejections this second
        self.rejected = 0  # the parser's count when strikes were last taken
        self.hellos = 0  # HELLOs asked for: one answered
        self.muted = False  # a frame of this read was refused: the rest of the read is dropped unanswered
        self.last_id = -1
        self.last_seq = -1
        self.last_result = -1
        self.closed = False

    def _on_frame(self, msg_id, seq, flags, body, n):
        self.link._frame(self, msg_id, seq, flags, body, n)


class HostLink:
    def __init__(self, node, listener, key_pad, urandom, timeout_ms, collect):
        """listener: a non-blocking listening socket (ready(): somebody waits; accept() as a socket's); key_pad:
        auth.pads(key) or None (no key: the link is read-only); urandom(n): n random bytes (the nonces);
        collect(): called after a read that handled frames (the board collects their garbage there)."""
        self.collect = collect
        self.node = node
        self.clock = node.clock
        self.listener = listener
        self.pad = key_pad
        self.urandom = urandom
        self.timeout_ms = timeout_ms
        self.conns = []  # type: list
        self.clients = 0  # len(conns), for the OLED
        self.controller = None
        self.controlled = False  # (for the OLED: controller is not None)
        self._buf = bytearray(_RX_CHUNK)
        now = self.clock.ticks_ms()
        self._read_ms = now
        self._accept_ms = now
        self._hb_ms = now
        self._stats_ms = now
        self._relay = None  # the client whose gains/config request is with the slave
        self._relay_id = 0
        self._relay_seq = 0
        self._disarm_when_still = False
        self._path = None  # an uploaded path: x, y in mm, interleaved (made by PATH_BEGIN, dropped by PATH_GO)
        self._path_n = 0
        self._path_got = 0
        self._path_kind = 0
        # counters (HOST_STATS; the simulator charges the work from them)
        self.frames = 0  # accepted
        self.bad_mac = 0
        self.stale = 0
        self.no_auth = 0  # needed authentication and had none, or this board has no key
        self.refused = 0  # every refusal: the three above and BUSY
        self.dropped = 0  # frames to a client that its socket did not take
        self.lost_controller = 0
        self.kicked = 0  # connections closed for their refusals or their silence
        self.reads = 0
        self.handled = 0  # frames handled, whatever their result, and frames the parsers rejected
        self.checked = 0  # authenticated frames checked (each an HMAC)
        self.sent = 0
        self.planned = 0  # goals built (a path's planning is the dearest thing a command does)

    # the main loop's calls ------------------------------------------------------------------------------------

    def poll(self, roomy):
        """Between ticks: new connections now and then, and what the clients sent. Returns True if it did work.
        roomy: the next tick is far enough away; if not, the sockets are read only when they have waited
        _STARVE_MS (the tick is then late by a frame's handling: a busy loop must not starve its controller)."""
        clock = self.clock
        now = clock.ticks_ms()
        waited = clock.ticks_diff(now, self._read_ms)
        if waited < _READ_MS or (waited < _STARVE_MS and not roomy):
            return False
        self._read_ms = now
        if clock.ticks_diff(now, self._accept_ms) >= _ACCEPT_MS:
            self._accept_ms = now
            self._accept()
        buf = self._buf
        for c in self.conns:
            self.reads += 1
            try:
                n = c.sock.readinto(buf)
            except OSError:
                n = 0
            if n is None:
                continue
            if n == 0:
                c.closed = True
                continue
            handled = self.handled
            c.muted = False
            c.parser.feed(buf, n)
            bad = c.parser.rejected() - c.rejected
            if bad:
                c.rejected += bad
                c.strikes += bad
                self.handled += bad
            if c.strikes > _STRIKES:
                c.closed = True  # a peer that floods refusals or garbage is not served
                self.kicked += 1
            if self.handled != handled and self.collect is not None:
                self.collect()  # (what a frame left: an HMAC's objects, a tuple of fields)
        self._drop_closed()
        return True

    def tick(self):
        """In the tick pass, after the slave's frames: the streams, heartbeats, relayed answers, the controller's
        timeout."""
        clock = self.clock
        now = clock.ticks_ms()
        node = self.node
        c = self.controller
        if c is not None and clock.ticks_diff(now, c.last_auth_ms) > self.timeout_ms:
            self._release()
        if self._disarm_when_still:
            s = node.link.speed
            if node.mode == 2 or node.mode == 3:  # ARMED, RUNNING: disarmed once the wheels are still
                if -_STILL_RAD_S < s[0] < _STILL_RAD_S and -_STILL_RAD_S < s[1] < _STILL_RAD_S:
                    self._disarm_when_still = False
                    node.disarm()
            elif node.mode != 1 or node._want < 0:  # (IDLE with an arm in flight: wait for it to land)
                self._disarm_when_still = False
        if self._relay is not None and not node.link.busy():
            self._relay_done()
        if not self.conns:
            return
        hb = clock.ticks_diff(now, self._hb_ms) >= _HEARTBEAT_MS
        if hb:
            self._hb_ms = now
        stats = clock.ticks_diff(now, self._stats_ms) >= _STATS_MS
        if stats:
            self._stats_ms = now
        for c in self.conns:
            if stats:
                c.strikes = 0
            if c is not self.controller and clock.ticks_diff(now, c.last_rx_ms) > _IDLE_MS:
                c.closed = True  # silent and not in control: its slot is for someone else
                self.kicked += 1
                continue
            if c.rate_hz and clock.ticks_diff(now, c.next_ms) >= 0:
                c.next_ms = clock.ticks_add(c.next_ms, c.period_ms)
                if clock.ticks_diff(now, c.next_ms) >= 0:  # fallen behind: start again from now
                    c.next_ms = clock.ticks_add(now, c.period_ms)
                self._send_pose(c)
            if hb:
                tx = c.tx
                struct.pack_into(_HB_FMT, tx.payload, 0, clock.ticks_diff(now, node._t0) & 0x3FFFFFFF, node.mode,
                                 node.fault, 0)
                self._send(c, M.HEARTBEAT, None)
            if stats and c.rate_hz:
                self._send_stats(c)
        self._drop_closed()

    # connections ----------------------------------------------------------------------------------------------

    def _accept(self):
        if not self.listener.ready():  # (asked first: accept() with nobody waiting raises, and an exception allocates)
            return
        try:
            got = self.listener.accept()
        except OSError:  # gone again
            return
        sock = got[0]
        if len(self.conns) >= _MAX_CLIENTS:
            old = None  # the newcomer may be the one that must stop the robot: the longest-silent observer goes
            for c in self.conns:
                if c is not self.controller and (old is None or
                                                 self.clock.ticks_diff(c.last_rx_ms, old.last_rx_ms) < 0):
                    old = c
            if old is None:
                try:
                    sock.close()
                except OSError:
                    pass
                return
            old.closed = True
            self.kicked += 1
            self._drop_closed()
        sock.setblocking(False)
        nonce = self.urandom(auth.NONCE_LEN)
        c = _Client(self, sock, self.pad, nonce)
        self.conns.append(c)
        self.clients = len(self.conns)
        self._hello(c)

    def _hello(self, c):
        """HELLO: sent on accepting, and once more to a client that asks (its first may have been lost)."""
        nonce = c.ver.nonce
        tx = c.tx
        p = tx.payload
        for i in range(auth.NONCE_LEN):  # byte by byte: as two u32s it would make big ints (heap) on the board
            p[i] = nonce[i]
        p[8] = 0 if self.pad is None else 1
        p[9] = 1 if self.controller is not None else 0
        p[10] = _MAX_RATE_HZ
        self._send(c, H.HELLO, None)

    def _drop_closed(self):
        i = len(self.conns) - 1
        while i >= 0:
            c = self.conns[i]
            if c.closed:
                self.conns.pop(i)
                self.clients = len(self.conns)
                try:
                    c.sock.close()
                except OSError:
                    pass
                if c is self.controller:
                    self._release()
                if c is self._relay:
                    self._relay = None
            i -= 1

    def _release(self):
        """The controller is gone: stop, then disarm once the wheels are still. Nothing resumes."""
        self.controller = None
        self.controlled = False
        self.lost_controller += 1
        node = self.node
        if node.mode == 3 or node.mode == 2 or (node.mode == 1 and node._want == M.ARMED):  # RUNNING, ARMED, arming
            node.stop()
            self._disarm_when_still = True

    # sending --------------------------------------------------------------------------------------------------

    def _send(self, c, msg_id, values):
        self.sent += 1
        try:
            whole = c.tx.send(c.sock, msg_id, values, 0)
        except OSError:
            c.closed = True
            return
        if not whole:
            self.dropped += 1  # (a part-written frame: the client's parser drops it at the next 0x00)

    def _ack(self, c, msg_id, seq, result):
        tx = c.tx
        struct.pack_into(_ACK_FMT, tx.payload, 0, msg_id, seq, result)
        self._send(c, M.ACK, None)

    def _send_pose(self, c):
        node = self.node
        o = node.odometry
        link = node.link
        g = node.goal
        w = node._wheels
        tx = c.tx
        struct.pack_into(_POSE_FMT, tx.payload, 0, node.clock.ticks_diff(node.clock.ticks_ms(), node._t0) &
                         0x3FFFFFFF, int(o.x * 1000.0), int(o.y * 1000.0), int(o.heading() * 1000.0),
                         int(w[0] * 100.0), int(w[1] * 100.0), int(link.speed[0] * 100.0),
                         int(link.speed[1] * 100.0), link.duty[0], link.duty[1], node.mode, node.fault,
                         0 if g is None else g.i, 0 if g is None else len(g.legs), node.goals_done & 0xFF)
        self._send(c, H.POSE, None)

    def _send_stats(self, c):
        link = self.node.link
        tx = c.tx
        struct.pack_into(_STATS_FMT, tx.payload, 0, link.frames_lost & 0xFFFF, link.parser.rejected() & 0xFFFF,
                         link.reboots & 0xFFFF, self.frames & 0xFFFF, self.bad_mac & 0xFFFF, self.stale & 0xFFFF,
                         self.no_auth & 0xFFFF, self.dropped & 0xFFFF, self.clients,
                         1 if self.controller is c else (2 if self.controller is not None else 0))
        self._send(c, H.HOST_STATS, None)

    # receiving ------------------------------------------------------------------------------------------------

    def _frame(self, c, msg_id, seq, flags, body, n):
        ack = flags & frame.FLAG_ACK_REQ
        self.handled += 1
        if c.muted:  # after a refusal in the same read: not handled, not answered (a flood costs one answer a read)
            c.strikes += 1
            return
        c.last_rx_ms = self.clock.ticks_ms()
        if seq == c.last_seq and msg_id == c.last_id:  # a link duplicate: answered as before, not applied again
            if ack and c.last_result >= 0:
                self._ack(c, msg_id, seq, c.last_result)
            return
        c.last_id = msg_id
        c.last_seq = seq
        result = self._command(c, msg_id, flags, body, n)
        c.last_result = result
        if result >= 0:
            if result == M.OK:
                self.frames += 1
            else:
                c.strikes += 1
                c.muted = True
                if result == H.AUTH or result == H.BUSY:
                    self.refused += 1
            if ack:
                self._ack(c, msg_id, seq, result)

    def _command(self, c, msg_id, flags, body, n):
        """The ACK result, or -1 when the answer comes later (a relayed request) or is a message of its own."""
        node = self.node
        authed = False
        if flags & frame.FLAG_AUTH:
            self.checked += 1
            r = c.ver.check(body, n)
            if r != auth.OK:
                if r == auth.BAD_MAC:
                    self.bad_mac += 1
                elif r == auth.STALE:
                    self.stale += 1
                else:
                    self.no_auth += 1
                return H.AUTH
            authed = True
            if self.controller is None:
                self.controller = c
                self.controlled = True
                self._disarm_when_still = False  # a new controller: the last one's leaving settles nothing now
            if self.controller is c:
                c.last_auth_ms = self.clock.ticks_ms()
        # anyone, authenticated or not: stop, read, choose a stream
        if msg_id == M.ESTOP:
            node.estop()
            return M.OK
        if msg_id == H.STOP:
            node.stop()
            return M.OK
        if msg_id == M.HEARTBEAT:
            return M.OK
        if msg_id == H.HELLO:
            c.hellos += 1
            if c.hellos == 1:
                self._hello(c)
            return -1
        if msg_id == H.STREAM:
            return self._stream(c, body[4])
        if msg_id == M.GET_GAINS or msg_id == M.GET_CONFIG:
            return self._relay_start(c, msg_id, M.unpack(msg_id, body), body[2])
        if not authed:
            self.no_auth += 1
            return H.AUTH
        if self.controller is not c:
            return H.BUSY
        v = H.unpack(msg_id, body) if msg_id in H.FORMATS else M.unpack(msg_id, body)
        if msg_id == M.SET_MODE:
            return self._set_mode(v[0], v[1])
        if msg_id == H.GOTO:
            return self._goto(v)
        if msg_id == H.PATH_BEGIN:
            if not 1 <= v[0] <= paths.MAX_POINTS or v[1] > _PATH_ROUND:
                return M.BAD_ARG
            self._path = None  # (first: the old one's RAM back before the new one's is taken)
            self._path = array("i", bytes(8 * v[0]))
            self._path_n = v[0]
            self._path_kind = v[1]
            self._path_got = 0
            return M.OK
        if msg_id == H.PATH_POINTS:
            return self._points(v)
        if msg_id == H.PATH_GO:
            return self._path_go(v[0], v[1])
        if msg_id == H.CURVE:
            return self._curve(v)
        if msg_id == M.SET_GAINS or msg_id == M.SET_CONFIG:
            return self._relay_start(c, msg_id, v, body[2])
        return M.UNSUPPORTED

    def _stream(self, c, rate):
        """A client not in control streams at most _OBSERVER_HZ, so that another always has the rest."""
        others = 0
        for o in self.conns:
            if o is not c:
                others += o.rate_hz
        if rate + others > _MAX_RATE_HZ or (c is not self.controller and rate > _OBSERVER_HZ):
            return M.BAD_ARG
        c.rate_hz = rate
        if rate:
            c.period_ms = 1000 // rate
            c.next_ms = self.clock.ticks_ms()
        return M.OK

    def _set_mode(self, mode, clear):
        node = self.node
        if clear:
            return node.clear()
        if mode == M.ARMED:
            return node.arm()
        if mode == M.DISARMED:
            if node.mode == 1:  # IDLE already
                return M.OK
            return node.disarm()
        return M.BAD_ARG

    def _goal(self, build, *args):
        """node.go() with the goal build(*args) makes; a goal the planner refuses is BAD_ARG."""
        node = self.node
        if node.mode != 2 and node.mode != 3:  # ARMED, RUNNING
            return M.BAD_STATE
        self.planned += 1
        try:
            goal = build(*args)
        except (ValueError, MemoryError):
            return M.BAD_ARG
        return node.go(goal)

    def _goto(self, v):
        p = self.node.planner
        heading = v[2] * 0.001 if v[3] else None
        return self._goal(p.point, self.node.pose(), v[0] * 0.001, v[1] * 0.001, heading)

    def _points(self, v):
        index = v[0]
        k = v[1]
        if index != self._path_got or not 1 <= k <= 3 or index + k > self._path_n:
            return M.BAD_ARG
        a = self._path
        if a is None:
            return M.BAD_ARG
        for j in range(k):
            a[2 * (index + j)] = v[2 + 2 * j]
            a[2 * (index + j) + 1] = v[3 + 2 * j]
        self._path_got = index + k
        return M.OK

    def _path_go(self, count, crc):
        n = self._path_n
        a = self._path
        if a is None or count != n or self._path_got != n or frame.crc16(bytes(a)) != crc:
            return M.BAD_ARG
        self._path = None  # its points are in the lists below: the goal is built from those
        xs = [a[2 * i] * 0.001 for i in range(n)]
        ys = [a[2 * i + 1] * 0.001 for i in range(n)]
        p = self.node.planner
        kind = self._path_kind
        pose = self.node.pose()
        if kind == _POINTS_STOP or kind == _POINTS_PASS:
            return self._goal(p.points, pose, xs, ys, kind == _POINTS_STOP)
        return self._goal(p.path, pose, xs, ys, None, "path", "round" if kind == _PATH_ROUND else "stop")

    def _curve(self, v):
        kind = v[0]
        size = v[2] * 0.001
        x, y, th = self.node.pose()
        p = self.node.planner
        if kind == _CIRCLE:
            return self._goal(_curve_goal, p, (x, y, th), paths.circle, size, x, y, th, v[1] or 1)
        if kind == _LEMNISCATE:
            return self._goal(_curve_goal, p, (x, y, th), paths.lemniscate, size, x, y, th)
        if kind == _ZIGZAG:
            return self._goal(_zigzag_goal, p, (x, y, th), v[1], size, v[3], v[4])
        return M.BAD_ARG

    def _relay_start(self, c, msg_id, values, seq):
        """A gains or configuration request, passed to the slave; its answer goes back in a later tick."""
        node = self.node
        if self._relay is not None or node.link.busy() or node._want >= 0:
            return H.BUSY
        if node.mode != 1:  # IDLE: the slave is disarmed (it refuses these while driving)
            return M.BAD_STATE
        self._relay = c
        self._relay_id = msg_id
        self._relay_seq = seq
        if msg_id == M.GET_GAINS:
            node.link.gains = None
        elif msg_id == M.GET_CONFIG:
            node.link.config = None
        node.link.request(msg_id, values)
        return -1

    def _relay_done(self):
        c = self._relay
        self._relay = None
        if c is None:
            return
        link = self.node.link
        msg_id = self._relay_id
        if link.req_state == 3:  # TIMED_OUT
            result = H.NO_REPLY
        else:
            result = link.req_result
        if result == M.OK and msg_id == M.GET_GAINS and link.gains is not None:
            self._send(c, M.GAINS, link.gains)
            return
        if result == M.OK and msg_id == M.GET_CONFIG and link.config is not None:
            self._send(c, M.CONFIG, link.config)
            return
        if result == M.OK and msg_id == M.SET_CONFIG:
            self.node.rehandshake()  # the decode mode may have changed: the odometry's counts per turn with it
        self._ack(c, msg_id, self._relay_seq, result)


def _curve_goal(planner, pose, make, *args):
    return planner.curve(pose, make(*args), "curve")


def _zigzag_goal(planner, pose, legs, leg_m, corner_deg, rounded):
    xs, ys = paths.zigzag_points(legs, leg_m, corner_deg, pose[0], pose[1], pose[2])
    return planner.path(pose, xs, ys, None, "zigzag", "round" if rounded else "stop")
