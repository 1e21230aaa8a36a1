"""Timing figures of the realtime loop (pure: numpy, and small compiled kernels): delays counted in a fixed-bin
histogram, which remembered command a state's effort reports, and the sample steps in a ring of answered stamps.

Used by the driver (tick lateness, answer latency; omx_sim_driver.driver) and the controller (the age of the
states it answers, the delay of its commands; omx_control.nodes.controller): O(1) to add at 1-4 kHz, percentiles
on demand. The kernels keep the controller's 10 Hz housekeeping, which shares the tick's thread, at a few µs
(numpy on these small arrays took ~0.24 ms a call: a state arriving meanwhile waited).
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


@nb.njit(cache=True, nogil=True)
def _rank_bins(counts, top, ranks):
    """For each rank: the first bin b <= top with counts[:b + 1].sum() >= rank (np.searchsorted of the cumulative
    counts, side 'left'), top + 1 when the ranks exceed the counts. Scans only as far as the largest rank needs."""
    out = np.full(ranks.shape[0], top + 1, dtype=np.int64)
    left = ranks.shape[0]
    total = 0
    for b in range(top + 1):
        total += counts[b]
        for j in range(ranks.shape[0]):
            if out[j] > top and total >= ranks[j]:
                out[j] = b
                left -= 1
        if left == 0:
            break
    return out


class DelayHistogram:
    """Delays (int ns) counted in `bin_ns` bins up to `max_ns` (later ones in the last bin), with their exact
    count, mean and max: O(1) to add (a 1-4 kHz tick), percentiles by a compiled scan of the counts up to the
    rank (~2 µs for delays of a few periods; np.cumsum of all 25,001 bins took ~0.1 ms, and a ring of 120,000
    samples ~2 ms per np.percentile, with the tick waiting). Default: 2 µs bins up to 50 ms. Percentiles are bin
    upper edges (the 2 µs resolution), clipped to the max seen; one in the last (overflow) bin is the max seen.
    `reset()` empties it in place (only the bins up to the max seen are cleared: no new 200 kB array, whose
    pages the tick would then fault in)."""

    def __init__(self, bin_ns: int = 2_000, max_ns: int = 50_000_000):
        self.bin_ns = int(bin_ns)
        self.counts = np.zeros(int(max_ns) // self.bin_ns + 1, dtype=np.int64)
        self._last = len(self.counts) - 1
        self.count = 0
        self.total_ns = 0
        self.max_ns = 0
        _rank_bins(self.counts, 0, np.ones(1))       # loads the kernel (numba's cache) here, not in a tick

    def reset(self) -> None:
        """No delays counted (as new)."""
        self.counts[: self._top() + 1] = 0
        self.count = self.total_ns = self.max_ns = 0

    def _top(self) -> int:
        """The highest bin with a count (the max seen's)."""
        return min(self.max_ns // self.bin_ns, self._last)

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
        ranks = np.ceil(np.asarray(qs, dtype=float) / 100.0 * self.count).clip(1, self.count)
        bins = _rank_bins(self.counts, self._top(), ranks)
        return [(self.max_ns if b >= self._last else min((int(b) + 1) * self.bin_ns, self.max_ns)) * 1e-9
                for b in bins]

    def mean_s(self) -> float:
        return self.total_ns / self.count * 1e-9 if self.count else 0.0


@nb.njit(cache=True, nogil=True)
def ring_gaps(stamps, written, new):
    """Samples missed between the newest `new` + 1 answered stamps of a ring (ns; `written` stamps written so far,
    the next at written % size): the sum over their positive steps of max(rint(step / period) − 1, 0), with
    period the smallest positive step among the stamps the ring holds; 0 when it holds none."""
    size = stamps.shape[0]
    count = min(written, size)
    start = written % size if count == size else 0
    period = 0
    for i in range(1, count):
        step = stamps[(start + i) % size] - stamps[(start + i - 1) % size]
        if step > 0 and (period == 0 or step < period):
            period = step
    gaps = 0
    if period == 0:
        return gaps
    for i in range(max(count - new, 1), count):
        step = stamps[(start + i) % size] - stamps[(start + i - 1) % size]
        if step > 0:
            gaps += max(int(np.rint(step / period)) - 1, 0)
    return gaps


@nb.njit(cache=True, nogil=True)
def median_step(stamps, count, newest, span_ns, least):
    """Median positive step (ns) between the first `count` stamps of `stamps` sorted: those within `span_ns`
    before `newest`, or the newest `least` + 1 if fewer; 0.0 when fewer than `least` steps are positive."""
    ordered = np.sort(stamps[:count])
    first = np.searchsorted(ordered, newest - span_ns)
    if count - first < least + 1:
        first = max(count - least - 1, 0)
    steps = np.diff(ordered[first:])
    steps = steps[steps > 0]
    if steps.size < least:
        return 0.0
    return float(np.median(steps))
