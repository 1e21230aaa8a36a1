"""Timing figures of the realtime loop (pure: numpy, and one small compiled kernel): delays counted in a fixed-bin
histogram, and which remembered command a state's effort reports.

Used by the driver (tick lateness, answer latency; omx_sim_driver.driver) and the controller (the age of the
states it answers, the delay of its commands; omx_control.nodes.controller): O(1) to add at 1-4 kHz, percentiles
on demand.
"""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def only_match(ring, values, tolerance):
    """Index of the one row of ring (R, n) equal to values (n,) within tolerance × (1 + max|values|) in every
    entry; -1 when no row or several rows match, or values are not finite. Rows of inf never match. The
    controller's command-delay measurement, every 4th state: ~1 µs against ~15 µs for the same numpy
    expression on these tiny arrays (abs, max, compare, flatnonzero), which ran inside the tick."""
    n = values.shape[0]
    scale = 0.0
    for i in range(n):
        a = abs(values[i])
        if not a <= 1.7976931348623157e308:            # NaN or inf
            return -1
        scale = max(scale, a)
    tol = tolerance * (1.0 + scale)
    found = -1
    for r in range(ring.shape[0]):
        same = True
        for i in range(n):
            if not abs(ring[r, i] - values[i]) <= tol:
                same = False
                break
        if same:
            if found >= 0:
                return -1
            found = r
    return found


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
