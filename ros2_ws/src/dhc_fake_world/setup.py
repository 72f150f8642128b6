from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dhc_fake_world"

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
    description="Fake-hardware world: simulated Creates and servos on ptys, ground-truth landmarks, motion-capture poses.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["fake_world = dhc_fake_world.fake_world_node:main",
                                  "fake_create3 = dhc_fake_world.fake_create3_node:main"]},
)
