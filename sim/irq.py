# The ESP8266's scheduled pin interrupts on the board's one CPU: a 4-slot queue that drops edges silently when full,
# each callback's CPU time, its latency, and GC pauses during which no callback runs (docs/encoders.md, docs/cpu.md).
#
# An edge's C ISR queues (handler, pin) at once; the callback leaves the queue when it is dispatched, and holds the
# CPU for `service_us` (its cost: dispatch plus handler, from the CPU calibration). When nothing else waits, it
# reads the pins `read_delay_us` after the edge (the measured latency); the read comes `read_offset_us` into its
# CPU time. Callbacks run between the main loop's bytecodes, so they take the CPU first: main_finish() says when a
# piece of main-loop work is done once the callbacks and GC pauses on the way have had theirs.
from bisect import bisect_left
from collections import deque

import numpy as np

DEFAULT_IRQ = {
    "queue_depth": 4,  # MICROPY_SCHEDULER_DEPTH, not overridden by the esp8266 port
    "service_us": 140.0,  # measured pin-in to pin-out through a soft handler (MP#3894), taken as the busy time
    "read_delay_us": 120.0,  # from the callback's dispatch to its first pin read
    "gc_pause_us": 1000.0,  # "on the order of 1 ms" (docs/reference/speed_python.rst)
    "gc_interval_us": 0.0,  # 0: no background GC (the slave allocates nothing while it drives)
    "gc_phase_us": 500.0,
    "read_offset_us": -1.0,  # dispatch to pin read; -1: min(read_delay_us, service_us)
}


_VECTOR_MIN = 96
# A background GC at least this many pauses apart: closer, the pauses take over half the CPU and the simulated main
# loop crawls a few us per pause (at 1.001 ms, 0.1 s simulated had not finished after 30 s of CPU); a board that collects
# that often does not drive anyway.
GC_INTERVAL_MIN_PAUSES = 2.0


class IrqService:
    def __init__(self, params=None):
        p = dict(DEFAULT_IRQ)
        if params:
            for k in params:
                if k not in p:
                    raise ValueError("unknown IRQ model parameter " + k)
                p[k] = float(params[k])
        self.depth = int(p["queue_depth"])
        self.service = p["service_us"]
        self.read_delay = p["read_delay_us"]
        self.gc_pause = p["gc_pause_us"]
        self.gc_interval = p["gc_interval_us"]
        self._gc_phase = p["gc_phase_us"]
        if self.depth < 1 or self.service <= 0 or self.read_delay < 0:
            raise ValueError("IRQ model needs queue_depth >= 1, service_us > 0 and read_delay_us >= 0")
        if self.gc_interval and not 0 < self.gc_pause * GC_INTERVAL_MIN_PAUSES <= self.gc_interval:
            raise ValueError("IRQ model needs gc_pause_us > 0 and gc_interval_us at least %g times gc_pause_us"
                             % GC_INTERVAL_MIN_PAUSES)
        self.read_offset = p["read_offset_us"]
        self.set_service(self.service)
        self._next_gc = p["gc_phase_us"] if self.gc_interval > 0 else float("inf")
        self._waiting = deque()  # start times of accepted callbacks that had not started at the last edge
        self._reads = []  # read time of each accepted callback whose handler has not run, in order
        self._srcs = []
        self._head = 0
        self._busy = []  # (start, end) of accepted callbacks that may still hold the CPU, in order
        self._busy_i = 0
        self.busy_us = 0.0  # CPU time of every accepted callback
        self.busy_until = 0.0  # end of the last accepted callback
        self.offered = 0
        self.dropped = 0
        self.queue_max = 0
        self.gc_count = 0

    def set_service(self, service_us):
        """The CPU time of the callbacks offered from now on (the handler's path can change with the hint)."""
        if service_us <= 0:
            raise ValueError("a callback's CPU time must be > 0")
        self.service = service_us
        off = self.read_offset
        self._offset = min(self.read_delay, service_us) if off < 0 else off
        self._wait = max(0.0, self.read_delay - self._offset)  # edge to dispatch when nothing else waits

    def _gc_window(self, t):
        """The first GC pause that ends after t: (start, end), or (inf, inf)."""
        if not self.gc_interval:
            return float("inf"), float("inf")
        k = (t - self._gc_phase - self.gc_pause) // self.gc_interval + 1
        if k < 0:
            k = 0
        start = self._gc_phase + k * self.gc_interval
        return start, start + self.gc_pause

    def main_finish(self, t, work):
        """When `work` us of main-loop CPU that starts at t is done: every callback accepted so far, and every GC
        pause, takes the CPU first. Callbacks of edges not offered yet are the caller's to offer first."""
        busy = self._busy
        i = self._busy_i
        n = len(busy)
        while i < n and busy[i][1] <= t:
            i += 1
        self._busy_i = i
        if i > 4096:
            del busy[:i]
            self._busy_i = i = 0
            n = len(busy)
        gs, ge = self._gc_window(t)
        while True:
            cs = busy[i][0] if i < n else float("inf")
            nxt = cs if cs < gs else gs
            if nxt >= t + work:
                return t + work
            if nxt > t:
                work -= nxt - t
                t = nxt
            if cs < gs:
                e = busy[i][1]
                if e > t:
                    t = e
                i += 1
            else:
                if ge > t:
                    t = ge
                gs, ge = self._gc_window(t)

    def main_work(self, t0, t1):
        """The main loop's CPU time between t0 and t1: what callbacks (accepted so far) and GC leave it."""
        busy = self._busy
        i = self._busy_i
        n = len(busy)
        while i < n and busy[i][1] <= t0:
            i += 1
        free = t1 - t0
        while i < n and busy[i][0] < t1:
            a, b = busy[i]
            free -= (b if b < t1 else t1) - (a if a > t0 else t0)
            i += 1
        if self.gc_interval:
            gs, ge = self._gc_window(t0)
            while gs < t1:
                free -= (ge if ge < t1 else t1) - (gs if gs > t0 else t0)
                gs, ge = self._gc_window(ge)
        return free if free > 0.0 else 0.0

    def _gc_shift(self, start):
        """Move a start time out of any GC pause it falls in."""
        while start >= self._next_gc:
            end = self._next_gc + self.gc_pause
            if start < end:
                start = end
            self._next_gc += self.gc_interval
            self.gc_count += 1
        return start

    def offer(self, times, sources):
        """Edges that raise an IRQ (sequences in time order, us); each is queued or dropped. Long batches go
        through numpy, short ones (a control period's worth at x1) through a plain loop, which is faster there."""
        n = len(times)
        if n == 0:
            return
        self.offered += n
        if n >= _VECTOR_MIN and self._offer_fast(np.asarray(times, dtype=float), np.asarray(sources)):
            return
        self._offer_each(list(times), list(sources))

    def _offer_fast(self, times, sources):
        """Vectorised when nothing is dropped and no GC pause intervenes (the usual case); False otherwise.
        Start times follow s_k = max(t_k, s_(k-1) + S) = k*S + max(busy, cummax(t_j - j*S))."""
        n = times.size
        service = self.service
        if self._next_gc <= max(self.busy_until, float(times[-1])) + (n + self.depth) * service:
            return False
        k = np.arange(n)
        starts = k * service + np.maximum(self.busy_until, np.maximum.accumulate(times + self._wait - k * service))
        ss = np.searchsorted(starts, times, side="right")
        occ = k - ss + (starts <= times)
        if self._waiting:
            old = np.array(self._waiting)
            occ = occ + (old.size - np.searchsorted(old, times, side="right"))
        top = int(occ.max())
        if top >= self.depth:
            return False
        if top + 1 > self.queue_max:
            self.queue_max = top + 1
        last = float(times[-1])
        while self._waiting and self._waiting[0] <= last:
            self._waiting.popleft()
        self._waiting.extend(starts[starts > last].tolist())
        st = starts.tolist()
        self._reads.extend((starts + self._offset).tolist())
        self._srcs.extend(sources.tolist())
        self._busy.extend([(a, a + service) for a in st])
        self.busy_us += n * service
        self.busy_until = st[-1] + service
        return True

    def _offer_each(self, times, sources):
        waiting = self._waiting
        reads = self._reads
        srcs = self._srcs
        cpu = self._busy
        depth = self.depth
        busy = self.busy_until
        service = self.service
        offset = self._offset
        wait = self._wait
        gc_at = self._next_gc
        dropped = 0
        accepted = 0
        qmax = self.queue_max
        for t, src in zip(times, sources):
            while waiting and waiting[0] <= t:
                waiting.popleft()
            n = len(waiting)
            if n >= depth:
                dropped += 1
                continue
            if n >= qmax:
                qmax = n + 1
            start = t + wait
            if busy > start:
                start = busy
            if start >= gc_at:
                start = self._gc_shift(start)
                gc_at = self._next_gc
            waiting.append(start)
            busy = start + service
            reads.append(start + offset)
            srcs.append(src)
            cpu.append((start, busy))
            accepted += 1
        self.dropped += dropped
        self.busy_until = busy
        self.busy_us += accepted * service
        self.queue_max = qmax

    def pop_due(self, t_end):
        """Callbacks whose pin read falls before t_end, in order: (read_times, sources) lists."""
        h = self._head
        j = bisect_left(self._reads, t_end, h)
        reads = self._reads[h:j]
        srcs = self._srcs[h:j]
        if j > 4096:
            del self._reads[:j]
            del self._srcs[:j]
            j = 0
        self._head = j
        return reads, srcs

    def pending(self):
        """Accepted callbacks whose handler has not run yet: (read_time, source) in order."""
        return tuple(zip(self._reads[self._head:], self._srcs[self._head:]))

    def cpu_free_at(self, t):
        """When the main program gets the CPU at or after t: after the callback running at t, or a GC pause."""
        return self.main_finish(t, 0.0)
