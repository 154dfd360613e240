# The ESP8266's scheduled pin interrupts: a 4-slot queue that drops edges silently when full, a service time per
# callback, and GC pauses during which no callback runs (defaults and sources: docs/encoders.md).
#
# An edge's C ISR queues (handler, pin) at once; the callback leaves the queue when it starts, which is when the
# CPU is free (the previous callback done, no GC running). It reads the pins `read_delay_us` after it starts
# (what the measured ~140 us pin-in to pin-out latency mostly is) and holds the CPU for `service_us`.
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
}


_VECTOR_MIN = 96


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
        if self.depth < 1 or self.service <= 0 or self.read_delay < 0 or self.read_delay > self.service:
            raise ValueError("IRQ model needs queue_depth >= 1 and 0 <= read_delay_us <= service_us")
        self._next_gc = p["gc_phase_us"] if self.gc_interval > 0 else float("inf")
        self._waiting = deque()  # start times of accepted callbacks that had not started at the last edge
        self._reads = []  # read time of each accepted callback whose handler has not run, in order
        self._srcs = []
        self._head = 0
        self.busy_until = 0.0  # end of the last accepted callback
        self._popped_end = 0.0
        self.offered = 0
        self.dropped = 0
        self.queue_max = 0
        self.gc_count = 0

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
        starts = k * service + np.maximum(self.busy_until, np.maximum.accumulate(times - k * service))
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
        self._reads.extend((starts + self.read_delay).tolist())
        self._srcs.extend(sources.tolist())
        self.busy_until = float(starts[-1]) + service
        return True

    def _offer_each(self, times, sources):
        waiting = self._waiting
        reads = self._reads
        srcs = self._srcs
        depth = self.depth
        busy = self.busy_until
        service = self.service
        delay = self.read_delay
        gc_at = self._next_gc
        dropped = 0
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
            start = busy if busy > t else t
            if start >= gc_at:
                start = self._gc_shift(start)
                gc_at = self._next_gc
            waiting.append(start)
            busy = start + service
            reads.append(start + delay)
            srcs.append(src)
        self.dropped += dropped
        self.busy_until = busy
        self.queue_max = qmax

    def pop_due(self, t_end):
        """Callbacks whose pin read falls before t_end, in order: (read_times, sources) lists."""
        h = self._head
        j = bisect_left(self._reads, t_end, h)
        reads = self._reads[h:j]
        srcs = self._srcs[h:j]
        if j > h:
            self._popped_end = reads[-1] - self.read_delay + self.service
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
        free = t
        if self._popped_end > free:
            free = self._popped_end
        reads = self._reads
        for i in range(self._head, len(reads)):
            start = reads[i] - self.read_delay
            if start > t:
                break
            if start + self.service > free:
                free = start + self.service
        g = self._next_gc
        if g <= free < g + self.gc_pause:
            free = g + self.gc_pause
        return free
