"""omx_control.timing's kernels against the numpy expressions they replaced (issue 11: the controller's tick and
its 10 Hz housekeeping share one thread): `only_match` (the command-delay measurement: fallback gains are judged
on the measured delay) finds the one remembered command a state's effort reports; `ring_gaps` and `median_step`
(the unanswered samples and the answered rate) and `DelayHistogram`'s percentiles and `reset`."""
from __future__ import annotations

import numpy as np

import pytest

from omx_control.timing import DelayHistogram, median_step, only_match, ring_gaps

TOLERANCE = 1e-9            # controller.ECHO_TOLERANCE


def numpy_match(ring, values, tolerance):
    """The controller's former expression: the one row within tolerance × (1 + max|values|), else -1."""
    matches = np.flatnonzero(np.abs(ring - values).max(axis=1) <= tolerance * (1.0 + np.abs(values).max()))
    return int(matches[0]) if matches.size == 1 else -1


def test_only_match_equals_the_numpy_expression_on_random_rings_with_repeats_and_unfilled_rows():
    """10,000 rings of 16 commands (4 joints): unfilled rows (inf), repeated commands (saturation, rest), efforts
    equal to a row, to a row within and beyond the tolerance, or to none; the same index (or -1) as numpy's."""
    rng = np.random.default_rng(11)
    found = {"one": 0, "none": 0}
    for _ in range(10_000):
        ring = rng.uniform(-4.0, 4.0, (16, 4))
        ring[rng.random(16) < 0.2] = np.inf
        if rng.random() < 0.3:
            ring[rng.integers(16)] = ring[rng.integers(16)]
        row = ring[rng.integers(16)]
        pick = rng.integers(4)
        values = (row.copy() if pick == 0 else row + 0.3e-9 if pick == 1 else row + 1e-6 if pick == 2
                  else rng.uniform(-4.0, 4.0, 4))
        if not np.isfinite(values).all():
            values = rng.uniform(-4.0, 4.0, 4)
        expected = numpy_match(ring, values, TOLERANCE)
        assert only_match(ring, values, TOLERANCE) == expected
        found["one" if expected >= 0 else "none"] += 1
    assert found["one"] > 3000 and found["none"] > 3000          # both outcomes exercised


def test_only_match_refuses_non_finite_efforts():
    ring = np.zeros((16, 4))
    assert only_match(ring, np.array([0.0, np.nan, 0.0, 0.0]), TOLERANCE) == -1
    assert only_match(ring, np.array([0.0, np.inf, 0.0, 0.0]), TOLERANCE) == -1
    ring[1:] = np.inf
    assert only_match(ring, np.zeros(4), TOLERANCE) == 0


RING = 256                  # controller.RATE_WINDOW
SPAN_NS = 200_000_000       # controller.RATE_SPAN_NS


def numpy_gaps(stamps, written, new):
    """The controller's former _count_gaps: steps of the ring in write order, period = the smallest positive one,
    missed samples in the newest `new` steps."""
    count = min(written, RING)
    ring = np.roll(stamps, -(written % RING))[-count:] if count == RING else stamps[:count]
    steps = np.diff(ring)
    positive = steps[steps > 0]
    if positive.size == 0:
        return 0
    recent = steps[-new:]
    return int(np.maximum(np.rint(recent[recent > 0] / positive.min()) - 1, 0).sum())


def numpy_median_step(stamps, count, newest):
    """The controller's former measured_rate, before 1e9 / step: the median positive step over the last 0.2 s of
    sorted stamps (at least 17 stamps), None for fewer than 16 positive steps."""
    ordered = np.sort(stamps[:count])
    recent = ordered[ordered >= newest - SPAN_NS]
    steps = np.diff(recent if recent.size >= 17 else ordered[-17:])
    steps = steps[steps > 0]
    return None if steps.size < 16 else float(np.median(steps))


def random_answers(rng, written):
    """A ring of RING answered stamps (ns) after `written` answers at 1 kHz with unanswered samples (runs of 1-5),
    a stall, an epoch change (the clock goes back: a new driver) and repeats, as the controller writes it."""
    stamps = np.zeros(RING, dtype=np.int64)
    t = int(rng.integers(0, 10**12))
    period = int(rng.choice([250_000, 1_000_000, 10_000_000]))
    for k in range(written):
        u = rng.random()
        step = (period * int(rng.integers(2, 7)) if u < 0.1 else period * 300 if u < 0.105
                else -int(rng.integers(1, 10**9)) if u < 0.11 else 0 if u < 0.115 else period)
        t += step
        stamps[k % RING] = t
    return stamps, t


def test_ring_gaps_and_median_step_equal_the_former_numpy_expressions():
    """3000 rings: partly filled and wrapped, gaps of 1-5 samples, a 300-period stall, clocks going back, repeated
    stamps, at 4 kHz, 1 kHz and 100 Hz; the same missed-sample counts and median steps as numpy."""
    rng = np.random.default_rng(12)
    seen_gaps = 0
    for _ in range(3000):
        written = int(rng.integers(2, 3 * RING))
        stamps, newest = random_answers(rng, written)
        count = min(written, RING)
        new = int(rng.integers(1, count))
        expected = numpy_gaps(stamps, written, new)
        assert ring_gaps(stamps, written, new) == expected
        seen_gaps += expected > 0
        if count >= 17:
            expected = numpy_median_step(stamps, count, newest)
            got = median_step(stamps, count, newest, SPAN_NS, 16)
            assert got == (0.0 if expected is None else expected)
    assert seen_gaps > 1000


def test_median_step_needs_16_positive_steps():
    stamps = np.zeros(RING, dtype=np.int64)
    stamps[:17] = np.arange(17) * 1_000_000
    assert median_step(stamps, 17, 16_000_000, SPAN_NS, 16) == 1_000_000.0
    stamps[16] = stamps[15]                                   # a repeat: 15 positive steps
    assert median_step(stamps, 17, int(stamps[16]), SPAN_NS, 16) == 0.0


def test_delay_histogram_reset_counts_afresh_in_the_same_bins():
    """reset() empties the histogram in place: percentiles, mean and max afterwards are those of the new delays
    alone, beyond the 50 ms overflow bin too."""
    rng = np.random.default_rng(3)
    h = DelayHistogram()
    bins = h.counts
    for d in rng.integers(0, 60_000_000, 5000):
        h.add(int(d))
    h.reset()
    assert h.count == 0 and h.max_ns == 0 and not h.counts.any() and h.counts is bins
    assert h.percentiles_s(50, 99) == [0.0, 0.0]
    delays = rng.lognormal(np.log(3e5), 0.3, 2000).astype(np.int64)
    for d in delays:
        h.add(int(d))
    for q, got in zip((50, 99), h.percentiles_s(50, 99)):
        assert got == pytest.approx(np.percentile(delays, q, method="inverted_cdf") * 1e-9 + 1e-6, abs=1.01e-6)
    assert h.mean_s() == pytest.approx(delays.mean() * 1e-9, rel=1e-12)
