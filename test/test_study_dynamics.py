"""`omx_study dynamics` (seed 000 Fig. 3) as a user runs it."""
import subprocess
import sys
from pathlib import Path

from omx_control.cli.study import main

BIN = Path(sys.executable).parent


def test_fig3_study_passes_and_writes_its_plot(tmp_path, capsys):
    assert main(["dynamics", "--output-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "[PASS] max |B q̈ + C q̇ + G − RNEA|" in out
    png = tmp_path / "dynamics_fig3.png"
    assert png.stat().st_size > 10_000
    data = (tmp_path / "dynamics_fig3.csv").read_text().splitlines()
    assert len(data) == 2002            # header + 2001 samples (2 s at 1 kHz)


def test_console_script_bad_argument_is_one_line_and_exit_2(tmp_path):
    run = subprocess.run([str(BIN / "omx_study"), "dynamics", "--duration", "-1"], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2
    assert "expected a number > 0" in run.stderr
    assert "Traceback" not in run.stderr
    run = subprocess.run([str(BIN / "omx_study"), "nosuchstudy"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "invalid choice" in run.stderr
