# The host end of the wire protocol: a transport-free Peer (frames out, messages in, link statistics), SerialLink,
# which runs a Peer over any pyserial URL with a reader thread and acknowledged requests, and RobotLink, the
# master's authenticated host link (TCP: the robot over Wi-Fi, or `ddr sim serve --robot`).
import os
import struct
import threading
import time
from collections import deque

from common import auth, frame
from common import host_messages as H
from common import messages as M
from ddr import protocol
from ddr.errors import DdrError


class LinkError(DdrError):
    pass


def result_name(result):
    return protocol.RESULTS[result] if result < len(protocol.RESULTS) else "result %d" % result


_HINTS = {H.AUTH: " (not authenticated: is this host's link key the robot's? `ddr provision` writes both)",
          H.BUSY: " (another client controls the robot, or a request is still with the slave)"}


class Message:
    def __init__(self, msg_id, seq, flags, values, t_rx):
        self.msg_id = msg_id
        self.seq = seq
        self.flags = flags
        self.values = values
        self.t_rx = t_rx  # host clock when it arrived (s)

    @property
    def name(self):
        return protocol.name(self.msg_id)

    def fields(self):
        return dict(zip(protocol.fields(self.msg_id), self.values))

    def __repr__(self):
        """As a person reads it: 'ACK SET_GAINS seq 143: OK' (the request's seq), else the name, seq and fields
        with modes, flags, results and errors named (ddr.wire_text)."""
        from ddr import wire_text

        v = self.values
        if self.msg_id == M.ACK:
            return "ACK %s seq %d: %s" % (wire_text.message_name(v[0]), v[1], wire_text.result_name(v[2]))
        return "%s seq %d: %s" % (self.name, self.seq, wire_text.fields_text(self.msg_id, v))


class Peer:
    """Encodes what the host sends and parses what it receives; no I/O, so tests and the simulator use it as is."""

    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self.tx = M.Encoder()
        self.parser = frame.Parser(self._on_frame, M.SCHEMAS, M.SIZES)
        self.inbox = deque(maxlen=4096)
        self.latest = {}
        self.seq_gap = 0
        self.received = 0
        self._last_seq = None
        self.pad = None  # auth.pads(key): frames are signed when sign=True
        self.sign = False
        self.nonce = None  # the connection's, from the robot's HELLO
        self.counter = 0
        self._auth_out = bytearray(frame.MAX_WIRE_AUTH)

    def frame(self, msg_id, values, ack=False, sign=None):
        """The wire bytes of one message (a fresh sequence number each call); signed (FLAG_AUTH, the next counter)
        when sign, or by default when self.sign."""
        flags = frame.FLAG_ACK_REQ if ack else 0
        if not (self.sign if sign is None else sign):
            struct.pack_into(protocol.FORMATS[msg_id], self.tx.payload, 0, *values)
            return bytes(self.tx.finish(msg_id, flags))
        if self.pad is None or self.nonce is None:
            raise LinkError("cannot sign %s: %s" % (protocol.name(msg_id), "no link key" if self.pad is None else
                                                    "no HELLO from the robot yet"))
        n = M.SIZES[msg_id]
        out = self._auth_out
        struct.pack_into(protocol.FORMATS[msg_id], out, frame.PAYLOAD_AT, *values)
        self.counter += 1
        struct.pack_into("<I", out, frame.PAYLOAD_AT + n, self.counter)
        flags |= frame.FLAG_AUTH
        seq = self.tx.seq
        signed = bytes([frame.VERSION << 4 | flags, msg_id, seq, n]) + bytes(out[frame.PAYLOAD_AT:
                                                                               frame.PAYLOAD_AT + n + 4])
        out[frame.PAYLOAD_AT + n + 4:frame.PAYLOAD_AT + n + auth.TRAILER] = auth.sign(self.pad, self.nonce, signed)
        w = frame.encode(msg_id, seq, None, n, M.SCHEMAS[msg_id], out, flags, auth.TRAILER)
        self.tx.seq = (seq + 1) & 0xFF
        return bytes(out[:w])

    def feed(self, data):
        self.parser.feed(data)

    def _on_frame(self, msg_id, seq, flags, body, n):
        if self._last_seq is not None and seq != self._last_seq:
            self.seq_gap += (seq - self._last_seq - 1) & 0xFF
        self._last_seq = seq
        msg = Message(msg_id, seq, flags, protocol.unpack(msg_id, body), self.clock())
        if msg_id == H.HELLO:  # a new connection's nonce: counters begin again (a repeated HELLO changes nothing)
            nonce = struct.pack("<II", msg.values[0], msg.values[1])
            if nonce != self.nonce:
                self.nonce = nonce
                self.counter = 0
        self.received += 1
        self.inbox.append(msg)
        self.latest[msg_id] = msg
        self.on_message(msg)

    def on_message(self, msg):
        """Called for every message as it arrives (SerialLink wakes its waiters here)."""

    def stats(self):
        p = self.parser
        return {"received": self.received, "crc_err": p.crc_err, "cobs_err": p.cobs_err, "overflow": p.overflow,
                "bad_len": p.bad_len, "bad_version": p.bad_version, "unknown_id": p.unknown_id,
                "seq_gap": self.seq_gap}


class SerialLink(Peer):
    """The protocol over a pyserial URL (/dev/ttyUSB0, socket://host:port, a pty, loop://)."""

    def __init__(self, url, baudrate=115200, ack_timeout_s=0.1, retries=3):
        import serial

        super().__init__()
        self.url = url
        try:
            self.ser = serial.serial_for_url(url, baudrate=baudrate, timeout=0.05, write_timeout=1.0)
        except (serial.SerialException, ValueError) as exc:
            raise LinkError("cannot open %s: %s" % (url, exc)) from None
        self.ack_timeout_s = ack_timeout_s
        self.retries = retries
        self._cond = threading.Condition()
        self._tx = threading.Lock()  # a frame is built and written under it: sequence numbers and counters go out
        # in the order they were taken (a signed frame overtaken by a later counter is refused as stale)
        self._running = True
        self._error = None
        self._thread = threading.Thread(target=self._reader, name="ddr-link-reader", daemon=True)
        self._thread.start()

    def _reader(self):
        import serial

        while self._running:
            try:
                data = self.ser.read(256)
            except (serial.SerialException, OSError) as exc:
                with self._cond:
                    self._error = str(exc)
                    self._cond.notify_all()
                return
            if data:
                with self._cond:
                    try:
                        self.feed(data)
                    except Exception as exc:  # a bug here must end the link loudly, not silently
                        self._error = "parser failed: %s" % exc
                        self._cond.notify_all()
                        return

    @property
    def error(self):
        """Why the link is down (the port failed, or the reader did), or None while it is up."""
        return self._error

    def on_message(self, msg):
        self._cond.notify_all()  # the reader holds the lock while it feeds

    def send(self, msg_id, values, sign=None):
        """Fire and forget (SET_SPEED is never retried: a newer command supersedes it)."""
        with self._tx:
            with self._cond:  # the encoder's buffers and sequence number are shared with request()
                data = self.frame(msg_id, values, sign=sign)
            self._write(data)

    def _write(self, data):
        import serial

        try:
            self.ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise LinkError("write failed: %s" % exc) from None

    def wait_for(self, pred, timeout_s, past=False, seen=None):
        """The first message arriving from now on (or after the first `seen` messages) that satisfies pred (with
        past=True, the newest one already received counts too), or None after timeout_s."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            if past:
                for msg in reversed(self.inbox):
                    if pred(msg):
                        return msg
            seen = self.received if seen is None else seen
            while True:
                fresh = list(self.inbox)[-(self.received - seen):] if self.received > seen else []
                seen = self.received
                for msg in fresh:
                    if pred(msg):
                        return msg
                left = deadline - time.monotonic()
                if left <= 0 or self._error:
                    return None
                self._cond.wait(left)

    def request(self, msg_id, values, reply_id=None, ack=None, sign=None):
        """A state-changing message with ACK_REQ, retried with a fresh sequence number up to `retries` times;
        returns the ACK (or, with reply_id, the reply message). Raises LinkError on NAK or silence.
        ack: ask for an ACK along with a reply (the master answers a refused read with one)."""
        seqs = set()  # an ACK for any attempt answers the request (a late one must not cause another try)
        ack = reply_id is None if ack is None else ack
        side = values[0] if msg_id == M.GET_GAINS else None  # a late GAINS for the other side is no answer

        def answer(m):
            if m.msg_id == M.ACK:
                return ack and m.values[0] == msg_id and m.values[1] in seqs
            return reply_id is not None and m.msg_id == reply_id and (side is None or m.values[0] == side)

        for _ in range(self.retries + 1):
            with self._tx:
                with self._cond:
                    data = self.frame(msg_id, values, ack=ack, sign=sign)
                    seqs.add((self.tx.seq - 1) & 0xFF)
                    seen = self.received  # taken before writing, so a reply the reader handles first is not missed
                self._write(data)
            msg = self.wait_for(answer, self.ack_timeout_s, seen=seen)
            if msg is None:
                if self._error:
                    break
                continue
            if msg.msg_id == M.ACK and msg.values[2] != M.OK:
                raise LinkError("%s refused: %s%s" % (protocol.name(msg_id), result_name(msg.values[2]),
                                                      _HINTS.get(msg.values[2], "")))
            return msg
        if self._error:
            raise LinkError("link to %s lost: %s" % (self.url, self._error))
        raise LinkError("no reply to %s after %d tries (link down?)" % (protocol.name(msg_id), self.retries + 1))

    def close(self):
        self._running = False
        self._thread.join(timeout=1.0)
        self.ser.close()


KEY_ENV = "DDR_KEY_FILE"  # a key file's path, when --key-file is not given
DEFAULT_KEY_FILE = os.path.join(os.path.expanduser("~"), ".config", "ddr", "robot.key")


def load_key(path=None):
    """The link key from a file of 64 hex digits (`ddr provision` writes it, owner-only): path, else $DDR_KEY_FILE,
    else ~/.config/ddr/robot.key. Returns None when no file is given and the default one does not exist."""
    explicit = path or os.environ.get(KEY_ENV)
    path = explicit or DEFAULT_KEY_FILE
    try:
        with open(path) as f:
            text = f.read().strip()
    except FileNotFoundError:
        if explicit:
            raise LinkError("no link key at %s (ddr provision writes it)" % path) from None
        return None
    except OSError as exc:
        raise LinkError("cannot read the link key %s: %s" % (path, exc.strerror)) from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != auth.KEY_LEN:
        raise LinkError("%s is not a link key (64 hex digits expected)" % path)
    return key


def path_crc(points_mm):
    """PATH_GO's check of an uploaded path: CRC-16 of its x, y (mm, int32 LE) in order."""
    return frame.crc16(b"".join(struct.pack("<ii", x, y) for x, y in points_mm))


# PATH_BEGIN kinds and CURVE kinds (master/host_link.py)
PATH_KINDS = {"points": 0, "points-pass": 1, "path": 2, "path-round": 3}
CURVE_KINDS = {"circle": 0, "lemniscate": 1, "zigzag": 2}


class RobotLink(SerialLink):
    """The master's host link over TCP (socket://robot:2323, or what `ddr sim serve --robot` prints). Frames that
    move the robot are signed with the link key; the first one signed takes control, and from then on a heartbeat
    thread keeps it (5 Hz, signed) until close(). Without a key the link is read-only: status, telemetry, STOP and
    ESTOP work, everything else is refused with one clear error."""

    HEARTBEAT_S = 0.2

    def __init__(self, url, key=None, ack_timeout_s=0.3, retries=3, hello_timeout_s=5.0):
        super().__init__(url, ack_timeout_s=ack_timeout_s, retries=retries)
        if key is not None:
            self.pad = auth.pads(key)
            self.sign = True
        # the robot says HELLO on accepting, and again when asked (pyserial's open() may have thrown the first away)
        self.send(H.HELLO, (0, 0, 0, 0, 0), sign=False)
        hello = self.wait_for(lambda m: m.msg_id == H.HELLO, hello_timeout_s, past=True, seen=0)
        if hello is None:
            self.close()
            raise LinkError("no HELLO from %s within %g s: is it the robot's host link (the master, port 2323)?"
                            % (url, hello_timeout_s))
        f = hello.fields()
        self.robot_has_key = bool(f["has_key"])
        self.max_rate_hz = f["max_rate_hz"]
        self.controlling = False
        self._goal_seen = self.received
        self._hb_stop = threading.Event()
        self._hb = threading.Thread(target=self._heartbeats, name="ddr-robot-heartbeat", daemon=True)
        self._hb.start()

    def _heartbeats(self):
        """Signed at 5 Hz while in control (the robot stops without them); unsigned once a second otherwise (a
        client that says nothing for 5 s loses its connection, and a signed one would take control)."""
        k = 0
        while not self._hb_stop.wait(self.HEARTBEAT_S):
            k += 1
            if self._error or not (self.controlling or k % 5 == 0):
                continue
            try:
                self.send(M.HEARTBEAT, (0, 0, 0, 0), sign=True if self.controlling else False)
            except LinkError:
                return

    def command(self, msg_id, values):
        """A signed, acknowledged command; the robot is ours from its ACK on."""
        if self.pad is None:
            raise LinkError("%s needs the link key: pass --key-file or set %s (ddr provision writes it)"
                            % (protocol.name(msg_id), KEY_ENV))
        if not self.robot_has_key:
            raise LinkError("the robot has no link key, so its link is read-only: provision it over USB "
                            "(ddr provision)")
        seen = self.received
        msg = self.request(msg_id, values)
        self.controlling = True
        if msg_id in (H.GOTO, H.PATH_GO, H.CURVE):
            self._goal_seen = seen
        return msg

    def ask(self, msg_id, values, reply_id):
        """A read, unsigned (a signed frame would take control): the reply, or one clear error."""
        return self.request(msg_id, values, reply_id=reply_id, ack=True, sign=False)

    # commands
    def arm(self):
        return self.command(M.SET_MODE, (M.ARMED, 0))

    def disarm(self):
        return self.command(M.SET_MODE, (M.DISARMED, 0))

    def clear(self):
        return self.command(M.SET_MODE, (M.DISARMED, 1))

    # stops and reads go unsigned: anyone may send them, and a signed frame would take control
    def stop(self):
        return self.request(H.STOP, (0,), sign=False)

    def estop(self):
        """Sent three times (a lost frame must not lose a stop), then acknowledged."""
        for _ in range(2):
            self.send(M.ESTOP, (0,), sign=False)
        return self.request(M.ESTOP, (0,), sign=False)

    def stream(self, rate_hz):
        return self.request(H.STREAM, (rate_hz,), sign=False)

    def goto(self, x_m, y_m, heading_rad=None):
        return self.command(H.GOTO, (_mm(x_m), _mm(y_m), 0 if heading_rad is None else round(heading_rad * 1000),
                                     0 if heading_rad is None else 1))

    def follow(self, points_m, kind="path"):
        """A waypoint list (m), sent in chunks of three and checked (count, CRC) before the robot moves."""
        if kind not in PATH_KINDS:
            raise LinkError("path kind must be one of " + ", ".join(PATH_KINDS))
        pts = [(_mm(x), _mm(y)) for x, y in points_m]
        if not 1 <= len(pts) <= 100:
            raise LinkError("a path has 1 to 100 points (got %d)" % len(pts))
        self.command(H.PATH_BEGIN, (len(pts), PATH_KINDS[kind]))
        for i in range(0, len(pts), 3):
            chunk = pts[i:i + 3]
            flat = [c for p in chunk for c in p] + [0] * (6 - 2 * len(chunk))
            self.command(H.PATH_POINTS, (i, len(chunk), *flat))
        return self.command(H.PATH_GO, (len(pts), path_crc(pts)))

    def curve(self, kind, size_m, legs=1, corner_deg=90, rounded=True):
        if kind not in CURVE_KINDS:
            raise LinkError("curve must be one of " + ", ".join(CURVE_KINDS))
        size = _mm(size_m)
        if not 1 <= size <= 65535 or not 0 <= legs <= 255 or not 0 <= corner_deg <= 255:
            raise LinkError("curve size 1 mm to 65.5 m, legs 0-255, corner 0-255 degrees")
        return self.command(H.CURVE, (CURVE_KINDS[kind], legs, size, corner_deg, 1 if rounded else 0))

    def wait_done(self, timeout_s=60.0):
        """After a goal (goto, follow, curve): the POSE that shows it ended (mode no longer RUNNING), as a dict;
        LinkError if it does not within timeout_s. Streams POSE at 5 Hz if no stream was asked for."""
        if self.latest.get(H.POSE) is None:
            self.stream(5)
        seen = self._goal_seen
        running = self.wait_for(lambda m: m.msg_id == H.POSE and m.values[10] == 3, timeout_s, seen=seen)
        if running is None:
            raise LinkError("the robot never started the goal within %g s" % timeout_s)
        end = self.wait_for(lambda m: m.msg_id == H.POSE and m.values[10] != 3, timeout_s)
        if end is None:
            raise LinkError("the goal did not end within %g s" % timeout_s)
        f = end.fields()
        if f["mode"] != 2:  # ARMED: done; anything else is a fault or an ESTOP
            raise LinkError("the goal ended in %s (%s)" % (protocol.MASTER_MODES[f["mode"]],
                                                            protocol.MASTER_FAULTS[f["fault"]]))
        if f["goals_done"] == running.fields()["goals_done"]:  # (the count goes up only when a goal is reached)
            raise LinkError("the goal was stopped before its end (at x %.3f m, y %.3f m)"
                            % (f["x_mm"] * 1e-3, f["y_mm"] * 1e-3))
        return f

    def get_gains(self, side):
        return self.ask(M.GET_GAINS, (side,), M.GAINS)

    def set_gains(self, values):
        return self.command(M.SET_GAINS, values)

    def get_config(self):
        return self.ask(M.GET_CONFIG, (0,), M.CONFIG)

    def set_config(self, values):
        return self.command(M.SET_CONFIG, values)

    def close(self):
        if hasattr(self, "_hb_stop"):
            self._hb_stop.set()
        super().close()


def _mm(v):
    mm = round(float(v) * 1000.0)
    if not -(1 << 31) <= mm < 1 << 31:
        raise LinkError("coordinate %g m is out of range" % v)
    return mm
