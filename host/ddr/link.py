# The host end of the wire protocol: a transport-free Peer (frames out, messages in, link statistics) and
# SerialLink, which runs a Peer over any pyserial URL with a reader thread and acknowledged requests.
import threading
import time
from collections import deque

from common import frame
from common import messages as M
from ddr import protocol
from ddr.errors import DdrError


class LinkError(DdrError):
    pass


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
        return "%s#%d%r" % (self.name, self.seq, self.values)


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

    def frame(self, msg_id, values, ack=False):
        """The wire bytes of one message (a fresh sequence number each call)."""
        return bytes(self.tx.encode(msg_id, values, frame.FLAG_ACK_REQ if ack else 0))

    def feed(self, data):
        self.parser.feed(data)

    def _on_frame(self, msg_id, seq, flags, body, n):
        if self._last_seq is not None and seq != self._last_seq:
            self.seq_gap += (seq - self._last_seq - 1) & 0xFF
        self._last_seq = seq
        msg = Message(msg_id, seq, flags, M.unpack(msg_id, body), self.clock())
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
        try:
            self.ser = serial.serial_for_url(url, baudrate=baudrate, timeout=0.05, write_timeout=1.0)
        except (serial.SerialException, ValueError) as exc:
            raise LinkError("cannot open %s: %s" % (url, exc)) from None
        self.ack_timeout_s = ack_timeout_s
        self.retries = retries
        self._cond = threading.Condition()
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

    def on_message(self, msg):
        self._cond.notify_all()  # the reader holds the lock while it feeds

    def send(self, msg_id, values):
        """Fire and forget (SET_SPEED is never retried: a newer command supersedes it)."""
        with self._cond:  # the encoder's buffers and sequence number are shared with request()
            data = self.frame(msg_id, values)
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

    def request(self, msg_id, values, reply_id=None):
        """A state-changing message with ACK_REQ, retried with a fresh sequence number up to `retries` times;
        returns the ACK (or, with reply_id, the reply message). Raises LinkError on NAK or silence."""
        seqs = set()  # an ACK for any attempt answers the request (a late one must not cause another try)
        for _ in range(self.retries + 1):
            with self._cond:
                data = self.frame(msg_id, values, ack=reply_id is None)
                seqs.add((self.tx.seq - 1) & 0xFF)
                seen = self.received  # taken before writing, so a reply the reader handles first is not missed
            self._write(data)
            if reply_id is None:
                msg = self.wait_for(lambda m: m.msg_id == M.ACK and m.values[0] == msg_id and m.values[1] in seqs,
                                    self.ack_timeout_s, seen=seen)
            else:
                side = values[0] if msg_id == M.GET_GAINS else None  # a late GAINS for the other side is no answer
                msg = self.wait_for(lambda m: m.msg_id == reply_id and (side is None or m.values[0] == side),
                                    self.ack_timeout_s, seen=seen)
            if msg is None:
                continue
            if reply_id is None and msg.values[2] != M.OK:
                raise LinkError("%s refused: %s" % (protocol.name(msg_id), protocol.RESULTS[msg.values[2]]))
            return msg
        raise LinkError("no reply to %s after %d tries (link down?)" % (protocol.name(msg_id), self.retries + 1))

    def close(self):
        self._running = False
        self._thread.join(timeout=1.0)
        self.ser.close()
