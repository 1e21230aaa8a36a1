"""omx_control: an ament_python package (ROS 2 Jazzy) that also installs with plain pip.

`colcon build` installs the console scripts under lib/omx_control (setup.cfg) for `ros2 run`;
`pip install -e '.[test]'` puts the same scripts on the venv's bin/.
"""
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "omx_control"
HERE = Path(__file__).parent


def tree(folder):
    """(install dir, files) pairs for every file under `folder`, for ament's share/ directory."""
    pairs = {}
    for path in sorted((HERE / folder).rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            rel = path.relative_to(HERE)
            pairs.setdefault(f"share/{PACKAGE}/{rel.parent}", []).append(str(rel))
    return list(pairs.items())


ROS = ["ros-jazzy-rclpy[fastrtps]==7.1.6", "ros-jazzy-common-interfaces"]
CLUSTER = ["distributed>=2024.1"]          # omx_tuner --cluster (Dask)
CORE = ["numpy>=1.26", "scipy>=1.11", "numba>=0.60", "pyyaml>=6", "matplotlib>=3.8",
        "pin>=3", "rosbags>=0.10", "mcap>=1.1", "pymoo>=0.6.1"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["omx_control", "omx_control.*", "omx_sim_driver", "omx_sim_driver.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *tree("config"),
        *tree("launch"),
    ],
    python_requires=">=3.10",
    install_requires=CORE,
    extras_require={"ros": ROS, "cluster": CLUSTER,
                    "test": ROS + CLUSTER + ["pytest>=7", "colcon-common-extensions>=0.3"]},
    zip_safe=True,
    maintainer="omx_control developers",
    maintainer_email="omx_control@example.com",
    description="PD with gravity compensation for OpenMANIPULATOR-X, simulated XM430 driver, GA tuning",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "omx_study = omx_control.cli.study:main",
            "omx_driver = omx_sim_driver.node:main",
            "omx_controller = omx_control.nodes.controller:main",
            "omx_goal = omx_control.nodes.goal:main",
            "omx_tuner = omx_control.tuner.cli:main",
            "omx_recorder = omx_control.bags.recorder:main",
            "omx_analyze = omx_control.bags.analyze:main",
            "omx_demo = omx_control.demo:main",
        ],
    },
)
