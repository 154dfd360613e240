# The ESP8266 IRQ service model: FIFO service, silent drops when the 4-slot queue is full, GC pauses, CPU hand-back.
import numpy as np

from sim.irq import IrqService


def offer(irq, times, sources):
    irq.offer(np.array(times, dtype=float), np.array(sources))


def due(irq, t):
    reads, srcs = irq.pop_due(t)
    return list(zip(reads, srcs))


def test_sparse_edges_are_all_served_after_the_read_delay():
    irq = IrqService({"service_us": 100, "read_delay_us": 80})
    offer(irq, [0.0, 1000.0, 2000.0], [0, 1, 2])
    assert irq.dropped == 0
    assert due(irq, 1e9) == [(80.0, 0), (1080.0, 1), (2080.0, 2)]


def test_a_burst_beyond_the_queue_is_dropped_silently():
    irq = IrqService({"queue_depth": 4, "service_us": 100, "read_delay_us": 0})
    # 10 edges 1 us apart: the first starts at once, four wait, the other five find the queue full
    offer(irq, [float(i) for i in range(10)], list(range(10)))
    assert irq.dropped == 5
    assert irq.queue_max == 4
    served = due(irq, 1e9)
    assert [s for _, s in served] == [0, 1, 2, 3, 4]
    assert [r for r, _ in served] == [0.0, 100.0, 200.0, 300.0, 400.0]


def test_a_steady_rate_below_the_service_rate_loses_nothing():
    irq = IrqService({"service_us": 140})
    offer(irq, [150.0 * i for i in range(10000)], [0] * 10000)
    assert irq.dropped == 0


def test_a_steady_rate_above_the_service_rate_loses_the_excess():
    irq = IrqService({"service_us": 140})
    n = 10000
    offer(irq, [70.0 * i for i in range(n)], [0] * n)
    assert abs(irq.dropped - n / 2) < 10


def test_a_gc_pause_holds_callbacks_and_fills_the_queue():
    irq = IrqService({"service_us": 10, "read_delay_us": 0, "gc_interval_us": 10000, "gc_phase_us": 1000,
                      "gc_pause_us": 1000})
    offer(irq, [1000.0 + 100 * i for i in range(10)], [0] * 10)  # ten edges during the pause
    assert irq.dropped == 6  # one for each edge after the fourth
    assert due(irq, 1e9)[0][0] == 2000.0  # the first waits for the end of the pause
    assert irq.gc_count == 1


def test_the_main_program_waits_for_the_running_callback():
    irq = IrqService({"service_us": 140, "read_delay_us": 120})
    offer(irq, [9950.0], [0])
    assert irq.cpu_free_at(10000.0) == 10090.0
    assert irq.cpu_free_at(20000.0) == 20000.0
