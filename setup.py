"""ament_python package `boom_slope` (colcon build on ROS 2 installs; `pip install -e .` in the venv)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "boom_slope"

# One executable per node, where `ros2 run boom_slope <node>` looks for it.
NODES = ["ultrasonic_driver", "roll_estimator", "slope_controller", "actuator_driver", "suspension_sim"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.xml") + glob("launch/*.launch.py"))),
    ],
    package_data={PACKAGE: ["py.typed"]},
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="boom_slope developers",
    maintainer_email="dev@boom-slope.org",
    description="Slow-active slope following for crop-sprayer booms, and the toolchain that tunes it.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [f"{node} = {PACKAGE}.nodes.{node}:main" for node in NODES]
        + ["boom-slope = boom_slope.cli:main"],
    },
)
