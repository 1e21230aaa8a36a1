"""`python -m omx_control.cli.precompile`: the numba cache filled in two processes (the model and plant here, the
tuner's rollout in a child), one with --jobs 1, and a child that fails is an error, not a silently empty cache.
(The test session itself runs precompile() with the default two jobs before any test: conftest.)"""
import subprocess
import sys

import pytest

from omx_control.cli import precompile as pc


def test_two_jobs_compile_the_tuner_part_in_a_child_and_a_failed_child_is_an_error(monkeypatch):
    started = []
    real = subprocess.Popen

    def failing_child(argv, **kwargs):
        started.append(argv)
        return real([sys.executable, "-c", "raise SystemExit(3)"], **kwargs)
    monkeypatch.setattr(pc.subprocess, "Popen", failing_child)
    with pytest.raises(RuntimeError, match="the tuner part exited 3"):
        pc.precompile(verbose=False, jobs=2)
    assert started == [[sys.executable, "-m", "omx_control.cli.precompile", "--part", "tuner"]]


def test_one_job_compiles_both_parts_in_this_process(monkeypatch):
    def no_child(*args, **kwargs):
        raise AssertionError("--jobs 1 started a child process")
    parts = []
    monkeypatch.setattr(pc.subprocess, "Popen", no_child)
    for name in ("model", "tuner"):
        monkeypatch.setattr(pc, f"_compile_{name}", lambda name=name: parts.append(name))
    assert pc.precompile(verbose=False, jobs=1) >= 0.0
    assert parts == ["model", "tuner"]


def test_the_cli_exits_0_on_a_filled_cache_and_2_on_an_unknown_part():
    ok = subprocess.run([sys.executable, "-m", "omx_control.cli.precompile"], capture_output=True, text=True,
                        timeout=300)
    assert ok.returncode == 0 and "numba kernels ready" in ok.stderr, ok.stderr
    bad = subprocess.run([sys.executable, "-m", "omx_control.cli.precompile", "--part", "nope"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "invalid choice: 'nope'" in bad.stderr, bad.stderr
