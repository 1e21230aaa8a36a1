"""omx_control.timing.only_match: the controller's command-delay measurement (issue 11: fallback gains judged on
the measured delay) finds the one remembered command a state's effort reports, as the numpy expression it
replaced did."""
from __future__ import annotations

import numpy as np

from omx_control.timing import only_match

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
