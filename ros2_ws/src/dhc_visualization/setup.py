from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dhc_visualization"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dhc maintainers",
    maintainer_email="dhc-maintainers@example.com",
    description="mission_markers node (landmarks, covariance ellipsoids, clusters, robot paths, tasks as a "
                "MarkerArray for RViz / Foxglove) and an optional Foxglove WebSocket bridge.",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "mission_markers = dhc_visualization.mission_markers_node:main",
        "foxglove_bridge = dhc_visualization.foxglove_bridge_node:main",
        "dhc-foxglove-layout = dhc_visualization.foxglove_layout:main",
    ]},
)
