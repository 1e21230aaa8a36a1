"""`omx_demo`, the main job (issue 9): tune (or take gains), driver + controller + recorder as processes, seed 000's
π/4 step, the bag analysed beside the tuner's prediction and Table IV."""
import json
import subprocess
import sys

import pytest
from conftest import REPO

GAINS = REPO / "config" / "gains" / "tuned_ise.yaml"


def demo(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "omx_control.demo", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def test_demo_with_tuned_gains_measures_what_the_tuner_predicted(tmp_path):
    """Stages 2-5 with config/gains/tuned_ise.yaml: exit 0, a progress line per stage, and the bag's indices over
    t ∈ [t0, t0 + 1 s] within 1 % of the tuner's prediction in its sidecar (IAE, ISE, ITAE, ITSE: measured here
    1e-4 relative; the lockstep loop over DDS is the tuner's plant sampled at 4 kHz), the plot and the result
    JSON written."""
    out = tmp_path / "demo"
    result = demo("--gains", GAINS, "--out", out)
    assert result.returncode == 0, result.stderr
    for stage in ("tune: skipped", "start:", "step:", "stop:", "analyse:", "done:"):
        assert stage in result.stderr, result.stderr
    saved = json.loads((out / "demo_result.json").read_text())
    predicted = json.loads((GAINS.parent / (GAINS.name + ".json")).read_text())["indices"]
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert saved["measured"][key] == pytest.approx(predicted[key], rel=0.01)
        assert saved["predicted"][key] == predicted[key]
    assert saved["paper_table4"]["ISE"] == 0.1280
    assert "ISE" in result.stdout and "Table IV (ISE)" in result.stdout
    assert (out / "step.png").stat().st_size > 10_000
    assert (out / "bag" / "metadata.yaml").exists()


def test_demo_tunes_first_when_no_gains_are_given(tmp_path):
    """Stage 1 (a small GA: population 8, 2 generations, to keep the test short): the tuner's YAML and sidecar
    are written and used, and the measured ISE is within 1 % of that sidecar's prediction."""
    out = tmp_path / "demo"
    result = demo("--population", 8, "--generations", 2, "--out", out)
    assert result.returncode == 0, result.stderr
    assert (out / "tuned_ise.yaml").exists()
    predicted = json.loads((out / "tuned_ise.yaml.json").read_text())["indices"]
    saved = json.loads((out / "demo_result.json").read_text())
    assert saved["measured"]["ISE"] == pytest.approx(predicted["ISE"], rel=0.01)


@pytest.mark.parametrize("args, message", [
    (["--gains", "no_such.yaml"], "no such file"),
    (["--population", "1"], "--population"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message):
    result = demo(*args, "--out", tmp_path / "d")
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_an_existing_bag_is_never_overwritten(tmp_path):
    (tmp_path / "d" / "bag").mkdir(parents=True)
    result = demo("--gains", GAINS, "--out", tmp_path / "d")
    assert result.returncode == 2 and "exists" in result.stderr
