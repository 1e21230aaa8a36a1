"""`omx_study closed_loop` (issue 10): seed 000's Table IV rows the way a user measures them — lockstep driver +
controller + recorder as processes over DDS, the π/4 step, the bag analysed — within 2 % of the tuner's in-process
rollout (IAE, ISE, ITAE, ITSE, L). Two rows here (ISE, and PTL, the slow set whose J0 is not ~0); `make studies`
runs all five."""
import json
import subprocess
import sys

import pytest

from omx_control.studies import closed_loop
from omx_control.tuner import report


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return closed_loop.run(tmp_path_factory.mktemp("closed_loop"), ("ise", "ptl"), plot=False)


def test_bag_indices_within_2_percent_of_the_rollout_and_the_paper_row_within_10(result):
    """The checks pass; measured here: bag/rollout 0.9999-1.0001 on IAE, ISE, ITAE, ITSE and L (the rollout's
    samples analysed like the bag's); and Table IV's ISE row within 10 % (Table IV test of the model)."""
    assert [c.passed for c in result.checks] == [True] * 4, result.report()
    for c in ("ise", "ptl"):
        row = result.data[c]
        for key in ("IAE", "ISE", "ITAE", "ITSE", "L"):
            assert row["bag_over_rollout"][key] == pytest.approx(1.0, abs=2e-3), (c, key)
        assert row["bag"]["ISE"] == pytest.approx(report.PAPER_TABLE4[c]["ISE"], rel=0.10)
        assert row["samples"] == 4001                       # [t0, t0 + 1 s] at 4 kHz, every sample recorded
    # PTL is still moving at t_f (J0 0.0176): the whole window was recorded (a run cut short once gave 7x)
    assert result.data["ptl"]["bag_over_rollout"]["J0"] == pytest.approx(1.0, rel=0.01)


def test_bad_criterion_is_one_line_exit_2():
    out = subprocess.run([sys.executable, "-m", "omx_control.cli.study", "closed_loop", "--criterion", "xyz"],
                         capture_output=True, text=True, timeout=120)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2 and len(lines) == 1 and "invalid choice: 'xyz'" in lines[0], out.stderr
