from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dhc_create3_bridge"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dhc maintainers",
    maintainer_email="dhc-maintainers@example.com",
    description="iRobot Create 3 / TurtleBot 4 base in place of create_driver: cmd_vel in; odom, hazards, battery, diagnostics out, over the robot's own ROS 2 topics.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["create3_bridge = dhc_create3_bridge.create3_bridge_node:main"]},
)
