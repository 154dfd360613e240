# The master's network in the simulator: listening sockets and connections with the board's non-blocking lwIP
# behaviour (accept() raises OSError when nobody waits; readinto() gives None for nothing yet, 0 for closed, else
# a count; write() takes what fits and says how much, or None). Two kinds: real localhost TCP (`ddr sim serve
# --robot`: any program connects as to the robot), and in-memory pairs for deterministic tests.
import errno
import select
import socket

_NOSIGNAL = getattr(socket, "MSG_NOSIGNAL", 0)


class TcpConn:
    def __init__(self, sock):
        self.sock = sock

    def setblocking(self, flag):
        self.sock.setblocking(flag)

    def readinto(self, buf):
        try:
            return self.sock.recv_into(buf)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return 0

    def write(self, data, n=None):  # (lwIP's stream write: write(buf) or write(buf, max_len))
        if n is not None:
            data = memoryview(data)[:n]
        try:
            return self.sock.send(data, _NOSIGNAL)  # a closed peer is an OSError here, never a SIGPIPE
        except (BlockingIOError, InterruptedError):
            return None

    def close(self):
        self.sock.close()


class TcpListener:
    """A listening socket on 127.0.0.1 (port 0: any free one; .port says which)."""

    def __init__(self, port=0, host="127.0.0.1"):
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            s.close()
            raise OSError(exc.errno, "cannot listen on %s:%d: %s" % (host, port, exc.strerror)) from None
        s.listen(4)
        s.setblocking(False)
        self.sock = s
        self.port = s.getsockname()[1]
        self._poll = select.poll()
        self._poll.register(s, select.POLLIN)

    def ready(self):
        """Somebody waits to be accepted (the board asks its select.poll; so does this)."""
        return bool(self._poll.poll(0))

    def accept(self):
        sock, addr = self.sock.accept()  # BlockingIOError (an OSError) when nobody waits, as lwIP's EAGAIN
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return TcpConn(sock), addr

    def close(self):
        self.sock.close()


class MemConn:
    """The board's end of an in-memory connection; `client` is the other end (send(), recv(), close())."""

    def __init__(self, capacity):
        self.capacity = capacity  # bytes the "socket" buffers towards the client before write() takes no more
        self.to_board = bytearray()
        self.to_client = bytearray()
        self.closed_by_client = False
        self.closed_by_board = False
        self.client = MemClient(self)

    def setblocking(self, flag):
        pass

    def readinto(self, buf):
        if self.closed_by_board:
            raise OSError(errno.EBADF, "closed")
        if not self.to_board:
            return 0 if self.closed_by_client else None
        n = min(len(buf), len(self.to_board))
        buf[:n] = self.to_board[:n]
        del self.to_board[:n]
        return n

    def write(self, data, n=None):
        if n is not None:
            data = memoryview(data)[:n]
        if self.closed_by_board:
            raise OSError(errno.EBADF, "closed")
        if self.closed_by_client:
            raise OSError(errno.ECONNRESET, "reset by peer")
        room = self.capacity - len(self.to_client)
        if room <= 0:
            return None
        n = min(room, len(data))
        self.to_client += bytes(data[:n])
        return n

    def close(self):
        self.closed_by_board = True


class MemClient:
    def __init__(self, conn):
        self._c = conn

    def send(self, data):
        if self._c.closed_by_board:
            raise ConnectionResetError("the robot closed the connection")
        self._c.to_board += data

    def recv(self):
        data = bytes(self._c.to_client)
        self._c.to_client.clear()
        return data

    def close(self):
        self._c.closed_by_client = True

    @property
    def closed(self):
        return self._c.closed_by_board


class MemListener:
    """connect() makes a connection the board accepts at its next look; returns the client's end."""

    def __init__(self, capacity=4096):
        self.capacity = capacity
        self.waiting = []

    def connect(self):
        c = MemConn(self.capacity)
        self.waiting.append(c)
        return c.client

    def ready(self):
        return bool(self.waiting)

    def accept(self):
        if not self.waiting:
            raise OSError(errno.EAGAIN, "nobody waiting")
        return self.waiting.pop(0), ("mem", 0)

    def close(self):
        pass
