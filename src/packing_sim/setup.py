"""ament_python package packing_sim (also pip-installable into a plain venv)."""
from setuptools import find_packages, setup

PACKAGE = "packing_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Packing planner maintainers",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'sim_node = packing_sim.sim_node:main',
            'executor_node = packing_sim.executor_node:main',
        ],
    },
)
