# The ESP8266's scheduled pin interrupts: a 4-slot queue that drops edges silently when full, a service time per
# callback, and GC pauses during which no callback runs (defaults and sources: docs/encoders.md).
#
# An edge's C ISR queues (handler, pin) at once; the callback leaves the queue when it starts, which is when the
# CPU is free (the previous callback done, no GC running). It reads the pins `read_delay_us` after it starts
# (what the measured ~140 us pin-in to pin-out latency mostly is) and holds the CPU for `service_us`.
from collections import deque

DEFAULT_IRQ = {
    "queue_depth": 4,  # MICROPY_SCHEDULER_DEPTH, not overridden by the esp8266 port
    "service_us": 140.0,  # measured pin-in to pin-out through a soft handler (MP#3894), taken as the busy time
    "read_delay_us": 120.0,  # from the callback's dispatch to its first pin read
    "gc_pause_us": 1000.0,  # "on the order of 1 ms" (docs/reference/speed_python.rst)
    "gc_interval_us": 0.0,  # 0: no background GC (the slave allocates nothing while it drives)
    "gc_phase_us": 500.0,
}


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
        self._next_gc = p["gc_phase_us"] if self.gc_interval > 0 else float("inf")
        self._waiting = deque()  # start times of accepted callbacks that have not started
        self._runs = deque()  # (read_time, source) of accepted callbacks whose handler has not been called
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
        """Edges that raise an IRQ, in time order (us); each is queued or dropped."""
        waiting = self._waiting
        runs = self._runs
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
            runs.append((start + delay, src))
        self.offered += len(times)
        self.dropped += dropped
        self.busy_until = busy
        self.queue_max = qmax

    def pop_due(self, t_end):
        """Callbacks whose pin read falls before t_end, in order: a list of (read_time, source)."""
        runs = self._runs
        out = []
        while runs and runs[0][0] < t_end:
            out.append(runs.popleft())
        if out:
            self._popped_end = out[-1][0] - self.read_delay + self.service
        return out

    def pending(self):
        """Accepted callbacks whose handler has not run yet: (read_time, source) in order."""
        return tuple(self._runs)

    def cpu_free_at(self, t):
        """When the main program gets the CPU at or after t: after the callback running at t, or a GC pause."""
        free = t
        if self._popped_end > free:
            free = self._popped_end
        for read, _ in self._runs:
            start = read - self.read_delay
            if start > t:
                break
            if start + self.service > free:
                free = start + self.service
        g = self._next_gc
        if g <= free < g + self.gc_pause:
            free = g + self.gc_pause
        return free
