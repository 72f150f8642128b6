"""Every ros2_ws/src/*/package.xml lists what its package's code imports.

The imports are derived from the code (``ast`` of every module, lazy imports inside
functions included) and mapped to what a manifest must name:

* a ROS package (``rclpy``, ``sensor_msgs``, ``launch_ros``, our own ``dhc_*``): an
  ``exec_depend`` (or ``depend``) on that package;
* a pip library that has a rosdep key: an ``exec_depend`` on the key
  (:data:`ROSDEP_KEYS`, checked against ros/rosdistro ``rosdep/python.yaml``);
* a pip library without any rosdep key (our own ``planner_core`` and ``dhc_hardware``,
  which are not ROS packages, and ``foxglove-sdk``): an
  ``<export><dhc_pip_depend>distribution</dhc_pip_depend></export>`` entry. rosdep ignores
  export tags, so ``rosdep install --from-paths ros2_ws/src --ignore-src`` resolves every
  key; ``scripts/setup.sh`` (or the Docker image) pip-installs these (docs/deployment.md).

A message type named as a string (``"sensor_msgs/msg/Image"``: the recorder and the
Foxglove bridge import such classes by name, the replay decodes them) makes its package a
dependency too. Interface packages list every package their .msg files reference as a ``depend`` (build
and run time). dhc_bringup also exec-depends on every package whose nodes it starts.
"""
import ast
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml"))

#: Python module -> rosdep key of the pip library that provides it. Keys as defined in
#: ros/rosdistro rosdep/python.yaml (checked at commit 8468e88c, 2026-08): the python3-*
#: keys map to the distribution's apt packages, python3-rosbags-pip and mcap-ros2-support
#: to pip. lz4 and zstandard have no Python rosdep key; they are requirements of the
#: ``mcap`` distribution, which mcap-ros2-support installs.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "cv2": "python3-opencv",
    "yaml": "python3-yaml",
    "serial": "python3-serial",
    "matplotlib": "python3-matplotlib",
    "psutil": "python3-psutil",
    "tqdm": "python3-tqdm",
    "rosbags": "python3-rosbags-pip",
    "mcap": "mcap-ros2-support",
    "mcap_ros2": "mcap-ros2-support",
    "lz4": "mcap-ros2-support",
    "zstandard": "mcap-ros2-support",
}
#: Python module -> pip distribution that has no rosdep key (named in <export>).
PIP_ONLY = {
    "planner_core": "planner_core",       # this repository's planner_core/ (not a ROS package)
    "dhc_hardware": "dhc_hardware",       # this repository's hardware/ (not a ROS package)
    "foxglove": "foxglove-sdk",           # PyPI; only foxglove_bridge needs it
}
#: ROS packages our code may import that are not in ros2_ws/src (module name = package name).
ROS_PACKAGES = {
    "rclpy", "launch", "launch_ros", "ament_index_python", "rcl_interfaces", "lifecycle_msgs",
    "builtin_interfaces", "std_msgs", "std_srvs", "geometry_msgs", "sensor_msgs", "nav_msgs",
    "diagnostic_msgs", "visualization_msgs", "tf2_msgs", "rosidl_runtime_py", "type_description_interfaces",
}


def _manifest(pkg):
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    assert root.get("format") == "3", pkg
    deps = {"exec": set(), "build": set()}
    for e in root:
        text = (e.text or "").strip()
        if e.tag in ("depend", "exec_depend"):
            deps["exec"].add(text)
        if e.tag in ("depend", "build_depend"):
            deps["build"].add(text)
    export = root.find("export")
    deps["pip"] = {(e.text or "").strip() for e in export.findall("dhc_pip_depend")} if export is not None else set()
    return deps


def _imports(pkg):
    """{top-level module: first file that imports it} of a package's code (not setup.py)."""
    found = {}
    for path in sorted((SRC / pkg).rglob("*.py")):
        if path.name == "setup.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                found.setdefault(name.split(".")[0], path.relative_to(SRC))
    return found


_TYPE_NAME = re.compile(r"^([a-z][a-z0-9_]*)/msg/[A-Z][A-Za-z0-9]*$")


def _named_types(pkg):
    """{package: first file} of the message types a package's code names as strings."""
    found = {}
    for path in sorted((SRC / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                m = _TYPE_NAME.match(node.value)
                if m:
                    found.setdefault(m.group(1), path.relative_to(SRC))
    return found


def _required(pkg):
    """(exec keys, pip distributions) a package's imports require, with the importing file."""
    keys, pip = {}, {}
    for module, where in _named_types(pkg).items():
        if module != pkg:
            keys[module] = where
    for module, where in _imports(pkg).items():
        if module in sys.stdlib_module_names or module == pkg:
            continue
        if module in PACKAGES or module in ROS_PACKAGES:
            keys[module] = where
        elif module in ROSDEP_KEYS:
            keys[ROSDEP_KEYS[module]] = where
        elif module in PIP_ONLY:
            pip[PIP_ONLY[module]] = where
        else:
            pytest.fail(f"{where} imports {module!r}: map it to a ROS package, a rosdep key or a "
                        f"pip-only distribution in {pathlib.Path(__file__).name}")
    return keys, pip


@pytest.mark.parametrize("pkg", PACKAGES)
def test_manifest_lists_every_import(pkg):
    deps = _manifest(pkg)
    keys, pip = _required(pkg)
    missing = {k: str(w) for k, w in keys.items() if k not in deps["exec"]}
    assert not missing, f"{pkg}/package.xml lacks exec_depend on {missing}"
    missing_pip = {k: str(w) for k, w in pip.items() if k not in deps["pip"]}
    assert not missing_pip, f"{pkg}/package.xml lacks <export><dhc_pip_depend> {missing_pip}"


PYTHON_PACKAGES = [p for p in PACKAGES if (SRC / p / "setup.py").is_file()]


@pytest.mark.parametrize("pkg", PYTHON_PACKAGES)
def test_manifest_names_nothing_unused(pkg):
    """A dependency of a Python package that nothing imports or names is stale (dhc_bringup:
    also the packages it starts)."""
    deps = _manifest(pkg)
    keys, pip = _required(pkg)
    allowed = set(keys) | _launched_packages(pkg)
    assert deps["exec"] - allowed == set(), f"{pkg}: unused {deps['exec'] - allowed}"
    assert deps["pip"] - set(pip) == set(), f"{pkg}: unused pip {deps['pip'] - set(pip)}"
    assert deps["pip"] <= set(PIP_ONLY.values())
    assert not set(deps["exec"]) & set(PIP_ONLY.values()), "pip-only libraries are not rosdep keys"


def _launched_packages(pkg):
    """Workspace packages named as string literals in dhc_bringup's code (nodes it starts)."""
    if pkg != "dhc_bringup":
        return set()
    names = set()
    for path in (SRC / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value in PACKAGES and node.value != pkg:
                names.add(node.value)
    return names


def test_bringup_depends_on_every_package_it_starts():
    from dhc_bringup import team
    from dhc_recorder.launch_spec import RECORDER_NODE
    started = {p for p, _ in team.ROBOT_NODES} | {p for p, _ in team.BASE_NODES.values()} \
        | {team.WORLD_NODE[0], team.LIFECYCLE_MANAGER[0], RECORDER_NODE[0], "dhc_visualization"}
    assert started <= _launched_packages("dhc_bringup")
    deps = _manifest("dhc_bringup")["exec"]
    assert started <= deps, started - deps
    assert {"launch", "launch_ros", "ament_index_python"} <= deps


def _interface_references(pkg):
    """Packages referenced by field types of a package's .msg/.srv files."""
    refs = set()
    for path in list((SRC / pkg).glob("msg/*.msg")) + list((SRC / pkg).glob("srv/*.srv")):
        for line in path.read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if not line or line == "---":
                continue
            ftype = line.split()[0]
            m = re.match(r"^([a-z][a-z0-9_]*)/[A-Z]\w*", ftype)
            if m:
                refs.add(m.group(1))
            elif ftype.split("[")[0] in ("Header",):
                refs.add("std_msgs")
            elif ftype.split("[")[0] in ("time", "duration"):
                refs.add("builtin_interfaces")
    return refs


@pytest.mark.parametrize("pkg", [p for p in PACKAGES if list((SRC / p).glob("msg/*.msg"))])
def test_interface_packages_depend_on_the_types_they_use(pkg):
    refs = _interface_references(pkg) - {pkg}
    assert refs, pkg
    deps = _manifest(pkg)
    assert refs <= deps["build"] and refs <= deps["exec"], refs - (deps["build"] & deps["exec"])


def test_the_import_scan_sees_lazy_imports():
    """The derivation is not vacuous: lazy imports inside functions are found."""
    assert "foxglove" in _imports("dhc_visualization")            # imported inside a method
    assert "zstandard" in _imports("dhc_replay")
    assert "planner_core" in _imports("dhc_bringup")
    assert {"dhc_interfaces", "sensor_msgs"} <= set(_named_types("dhc_recorder"))


def test_pip_only_libraries_are_documented():
    readme = (ROOT / "docs" / "deployment.md").read_text()
    assert "dhc_pip_depend" in readme and "rosdep install" in readme
    for dist in PIP_ONLY.values():
        assert dist in readme, dist


@pytest.mark.parametrize("pkg", PACKAGES)
def test_manifests_parse_with_catkin_pkg(pkg):
    """The parser colcon and rosdep use reads the same dependencies, without warnings."""
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    warnings = []
    parsed = catkin_pkg.parse_package(str(SRC / pkg / "package.xml"), warnings=warnings)
    assert warnings == [] and parsed.name == pkg
    assert {d.name for d in parsed.exec_depends} == _manifest(pkg)["exec"]
    pip = {e.content for e in parsed.exports if e.tagname == "dhc_pip_depend"}
    assert pip == _manifest(pkg)["pip"]
