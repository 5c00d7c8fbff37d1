"""ament_python package ``ldog``: the LittleDog stack's nodes, cores and tools."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ldog"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["ldog_common*", "ldog_control*", "ldog_planner*", "ldog_sim*", "ldog_tools*",
                                    "msg_defs"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ldog developers",
    maintainer_email="ldog@example.org",
    description="Compliant LittleDog locomotion over rough terrain (Buchli et al.) on ROS 2 Jazzy.",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "ldog_sim = ldog_sim.node:main",
            "ldog_controller = ldog_control.node:main",
            "ldog_planner = ldog_planner.node:main",
            "ldog_plan = ldog_planner.cli:main",
            "ldog_record = ldog_tools.recording.record:main",
            "ldog_replay = ldog_tools.recording.replay:main",
            "ldog_foxglove = ldog_tools.bringup.foxglove_bridge:main",
            "ldog_fault_relay = ldog_tools.faults.fault_relay:main",
            "ldog_walk = ldog_tools.bringup.walk:main",
            "ldog_report = ldog_tools.analysis.report:main",
            "ldog_experiment = ldog_tools.experiments.experiment:main",
        ],
    },
)
