"""The ROS install path (issue 9, README "ROS 2 install"): `colcon build` of this package into a temporary
workspace installs what `ros2 run`, `ros2 launch` and ament rely on, and an installed executable finds its
config through the share directory (ament_index_python), not through the source tree.

colcon comes from PyPI (`colcon-common-extensions`, a test dependency); no ROS install is needed for an
ament_python package.
"""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / "colcon"
SKIP = {".git", ".venv", "build", "install", "log", "out", "demo_out", "__pycache__", ".pytest_cache"}


def console_scripts() -> dict[str, str]:
    """setup.py's console_scripts: name -> 'module:function' (read from the source, not from an installed copy)."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict) and any(isinstance(k, ast.Constant) and k.value == "console_scripts"
                                              for k in node.keys):
            scripts = ast.literal_eval(node.values[[k.value for k in node.keys].index("console_scripts")])
            return dict(line.replace(" ", "").split("=", 1) for line in scripts)
    raise AssertionError("no console_scripts in setup.py")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A colcon workspace with a copy of this checkout in src/ (the checkout itself stays untouched), built."""
    ws = tmp_path_factory.mktemp("colcon_ws")
    shutil.copytree(REPO, ws / "src" / "omx_control",
                    ignore=lambda folder, names: [n for n in names if n in SKIP or n.endswith(".egg-info")])
    done = subprocess.run([str(COLCON), "build", "--event-handlers", "console_direct-"], cwd=ws,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return ws


def test_colcon_build_installs_every_executable_under_lib(workspace):
    """`ros2 run omx_control NAME` runs install/omx_control/lib/omx_control/NAME: one executable file per
    console script of setup.py (the recorder, analyser, demo and tuner among them)."""
    lib = workspace / "install" / "omx_control" / "lib" / "omx_control"
    scripts = console_scripts()
    assert {"omx_driver", "omx_controller", "omx_goal", "omx_recorder", "omx_analyze", "omx_demo", "omx_tuner",
            "omx_study"} <= set(scripts)
    for name in scripts:
        assert (lib / name).is_file() and os.access(lib / name, os.X_OK), name


def test_colcon_build_installs_the_share_directory_and_the_ament_index_entry(workspace):
    """`ros2 launch omx_control X.launch.py` and get_package_share_directory read share/omx_control: package.xml,
    every file of config/ and launch/, and the ament index marker share/ament_index/resource_index/packages."""
    prefix = workspace / "install" / "omx_control"
    share = prefix / "share" / "omx_control"
    assert (share / "package.xml").read_text() == (REPO / "package.xml").read_text()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "omx_control").is_file()
    for folder in ("config", "launch"):
        source = sorted(p.relative_to(REPO) for p in (REPO / folder).rglob("*")
                        if p.is_file() and "__pycache__" not in p.parts)
        assert source, folder
        for rel in source:
            assert (share / rel).read_bytes() == (REPO / rel).read_bytes(), rel
    assert list((share / "launch").glob("*.launch.py"))


def test_an_installed_executable_finds_its_config_through_the_share_directory(workspace):
    """With the workspace's environment (AMENT_PREFIX_PATH, PYTHONPATH as `source install/setup.bash` sets them),
    the installed omx_control is imported (not the checkout), config_dir() is share/omx_control/config, and the
    installed `omx_study dynamics` loads the OM-X from there and passes its check (seed 000 Fig. 3, 1e-9 N·m)."""
    prefix = workspace / "install" / "omx_control"
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site))
    probe = subprocess.run([sys.executable, "-c", "import omx_control, omx_control.config as c; "
                            "print(omx_control.__file__); print(c.config_dir())"],
                           cwd=workspace, env=env, capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    module, config = probe.stdout.split()
    assert Path(module).is_relative_to(site)
    assert Path(config) == prefix / "share" / "omx_control" / "config"
    out = workspace / "study"
    done = subprocess.run([str(prefix / "lib" / "omx_control" / "omx_study"), "dynamics", "--duration", "0.2",
                           "--no-plot", "--output-dir", str(out)], cwd=workspace, env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "[PASS]" in done.stdout and "[FAIL]" not in done.stdout
    assert (out / "dynamics_fig3.csv").is_file()
