"""CPU-time measurements for a shared, oversubscribed machine.

Wall time there counts the time a process waits for a core; the CPU time of the calling thread does not, so
the best CPU time over interleaved batches is the fairer per-call cost when other work shares the cores (the
rhs and jac of a generated module run in one thread: sparse products and elementwise numpy).
"""

from __future__ import annotations

import statistics
import time
from typing import Callable


def _batch(fn: Callable[[], object], n: int) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per call over ``n`` calls."""
    c0, w0 = time.thread_time(), time.perf_counter()
    for _ in range(n):
        fn()
    return (time.thread_time() - c0) / n, (time.perf_counter() - w0) / n


def batch_size(fn: Callable[[], object], min_batch: float = 0.05) -> int:
    """Calls per batch so that a batch takes at least ``min_batch`` CPU seconds."""
    n = 1
    while True:
        cpu, _ = _batch(fn, n)
        if cpu * n >= min_batch or n >= 100_000:
            return n
        n *= 4


def interleaved_cpu(fns: list[Callable[[], object]], rounds: int = 30, min_batch: float = 0.02
                    ) -> list[dict[str, float]]:
    """Per-call cost of each of ``fns``, batches alternating between them: best and median CPU time, best
    wall time (seconds), and the median over rounds of the ratio to ``fns[0]``'s batch in the same round
    (neighbours in time see the same load, so this ratio is the steadiest figure)."""
    sizes = [batch_size(fn, min_batch) for fn in fns]
    cpu: list[list[float]] = [[] for _ in fns]
    wall: list[list[float]] = [[] for _ in fns]
    for _ in range(rounds):
        for k, (fn, n) in enumerate(zip(fns, sizes)):
            c, w = _batch(fn, n)
            cpu[k].append(c)
            wall[k].append(w)
    return [{"cpu": min(c), "cpu_median": statistics.median(c), "wall": min(w),
             "ratio": statistics.median(a / b for a, b in zip(c, cpu[0]))} for c, w in zip(cpu, wall)]


def median_cpu(fn: Callable[[], object], min_total: float = 1.0, min_repeats: int = 5, max_repeats: int = 200
               ) -> dict[str, float]:
    """Median CPU and wall time per call over single calls (for calls too slow to batch), after a warm-up."""
    fn()
    cpu, wall = [], []
    started = time.perf_counter()
    while len(cpu) < max_repeats and (len(cpu) < min_repeats or time.perf_counter() - started < min_total):
        c, w = _batch(fn, 1)
        cpu.append(c)
        wall.append(w)
    return {"cpu": statistics.median(cpu), "wall": statistics.median(wall), "repeats": len(cpu)}
