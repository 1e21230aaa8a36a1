"""Timing figures of the realtime loop (pure, numpy only): delays counted in a fixed-bin histogram.

Used by the driver (tick lateness, answer latency; omx_sim_driver.driver) and the controller (the age of the
states it answers; omx_control.nodes.controller): O(1) to add at 1-4 kHz, percentiles on demand.
"""
from __future__ import annotations

import numpy as np


class DelayHistogram:
    """Delays (int ns) counted in `bin_ns` bins up to `max_ns` (later ones in the last bin), with their exact
    count, mean and max: O(1) to add (a 1-4 kHz tick), percentiles from the cumulative counts in ~0.1 ms
    (a ring of 120,000 samples took ~2 ms per np.percentile, with the tick waiting). Default: 2 µs bins up
    to 50 ms. Percentiles are bin upper edges (the 2 µs resolution), clipped to the max seen; one in the last
    (overflow) bin is the max seen."""

    def __init__(self, bin_ns: int = 2_000, max_ns: int = 50_000_000):
        self.bin_ns = int(bin_ns)
        self.counts = np.zeros(int(max_ns) // self.bin_ns + 1, dtype=np.int64)
        self._last = len(self.counts) - 1
        self.count = 0
        self.total_ns = 0
        self.max_ns = 0

    def add(self, delay_ns: int) -> None:
        delay_ns = max(int(delay_ns), 0)
        self.counts[min(delay_ns // self.bin_ns, self._last)] += 1
        self.count += 1
        self.total_ns += delay_ns
        if delay_ns > self.max_ns:
            self.max_ns = delay_ns

    def percentiles_s(self, *qs: float) -> list:
        """The q-th percentiles (0-100) in s (0.0 before the first delay)."""
        if not self.count:
            return [0.0 for _ in qs]
        cumulative = np.cumsum(self.counts)
        ranks = np.ceil(np.asarray(qs, dtype=float) / 100.0 * self.count).clip(1, self.count)
        bins = np.searchsorted(cumulative, ranks)
        return [(self.max_ns if b >= self._last else min((int(b) + 1) * self.bin_ns, self.max_ns)) * 1e-9
                for b in bins]

    def mean_s(self) -> float:
        return self.total_ns / self.count * 1e-9 if self.count else 0.0
