"""Issue 9's layout: the ROS plumbing is `omx_control.ros`, `omx_control.nodes` holds nodes, and the simulated
driver (another package) does not import the controller's folder."""
import subprocess
import sys

from conftest import REPO


def loaded_modules(module: str) -> set:
    code = f"import sys, {module}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


def test_the_driver_imports_the_ros_plumbing_and_not_the_controllers_folder():
    mods = loaded_modules("omx_sim_driver.node")
    assert {"omx_control.ros", "omx_control.ros.runtime", "omx_control.ros.wire"} <= mods
    assert not [m for m in mods if m.startswith("omx_control.nodes")]


def test_nodes_holds_nodes_only():
    assert sorted(p.name for p in (REPO / "omx_control" / "nodes").glob("*.py")) == \
        ["__init__.py", "controller.py", "goal.py"]
