from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dhc_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dhc maintainers",
    maintainer_email="dhc-maintainers@example.com",
    description="Team description, launcher and mission command for dhc robot teams",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dhc_launch = dhc_bringup.launcher:main",
            "dhc-mission = dhc_bringup.mission:console_main",
            "robot_container = dhc_bringup.robot_container:main",
        ],
    },
)
