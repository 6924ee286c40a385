"""ament_python package packing_planner (also pip-installable into a plain venv)."""
from setuptools import find_packages, setup

PACKAGE = "packing_planner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["checkpoints/*.pt"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", ["launch/packing.launch.py"]),
        ("share/" + PACKAGE + "/config", ["config/packing.yaml", "config/train_manager.yaml", "config/train_worker.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # the shipped checkpoints are read as files
    maintainer="Packing planner maintainers",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'packing = packing_planner.cli:main',
            'manager_node = packing_planner.ros.manager_node:main',
            'worker_node = packing_planner.ros.worker_node:main',
        ],
    },
)
