from glob import glob

from setuptools import find_packages, setup

package_name = "quad_mrp_control"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/vehicles", glob("config/vehicles/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="quad_mrp_control developers",
    maintainer_email="dev@quad-mrp.local",
    description=(
        "Saturated MRP-based hybrid trajectory-tracking controller for "
        "quadrotors (Martins, Cardeira, Oliveira, Automatica 2024)"
    ),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "certify = quad_mrp_control.certify:main",
            "scenario = quad_mrp_control.scenario:main",
            "controller_node = quad_mrp_control.nodes.controller_node:main",
            "reference_node = quad_mrp_control.nodes.reference_node:main",
            "reference_relay = quad_mrp_control.nodes.reference_relay:main",
            "sim_node = sim_node.node:main",
            "quad_mrp_launch = quad_mrp_control.tools.orchestrator:main",
            "recorder = quad_mrp_control.nodes.recorder_node:main",
            "analyze = quad_mrp_control.analyze:main",
            "montecarlo = quad_mrp_control.montecarlo:main",
            "tune = quad_mrp_control.tune:main",
            "ensemble = quad_mrp_control.ensemble:main",
        ],
    },
)
