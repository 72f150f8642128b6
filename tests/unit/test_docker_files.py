"""docker/: every path the Dockerfile, the entry point and the compose file reference exists.

There is no Docker engine here, so the image is never built in CI; these checks make
sure the files stay consistent with the repository (COPY sources, launch files and
their arguments, team file and robots, environment variables), and the entry point's
argument mapping is exercised with a stand-in ``ros2``.
"""
import ast
import glob
import os
import pathlib
import re
import shlex
import subprocess

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
DOCKERFILE = DOCKER / "robot.Dockerfile"
ENTRYPOINT = DOCKER / "entrypoint.sh"
COMPOSE = DOCKER / "compose.fake-team.yaml"
LAUNCH = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "launch"


def _instructions():
    """(INSTRUCTION, argument string) of the Dockerfile, continuation lines joined."""
    out, buf = [], ""
    for line in DOCKERFILE.read_text().splitlines():
        s = line.strip()
        if not buf and (not s or s.startswith("#")):
            continue
        if s.startswith("#"):
            continue
        buf += (" " if buf else "") + s.rstrip("\\").strip()
        if not s.endswith("\\"):
            word, _, rest = buf.partition(" ")
            out.append((word.upper(), rest.strip()))
            buf = ""
    return out


def _copies():
    """[(sources, destination)] of COPY/ADD, destinations made absolute with WORKDIR."""
    workdir, out = "/", []
    for ins, arg in _instructions():
        if ins == "WORKDIR":
            workdir = arg
        if ins in ("COPY", "ADD"):
            parts = [p for p in shlex.split(arg) if not p.startswith("--")]
            dest = parts[-1]
            out.append((parts[:-1], dest if dest.startswith("/") else f"{workdir.rstrip('/')}/{dest}"))
    return out


def _image_to_repo(path):
    """Repository path of a file inside the image (through the COPY instructions)."""
    for sources, dest in _copies():
        for src in sources:
            d = dest.rstrip("/")
            if path == d or path.startswith(d + "/"):
                rel = path[len(d):].lstrip("/")
                return ROOT / src.rstrip("/") / rel if src.endswith("/") else ROOT / src
    return None


def _launch_arguments(name):
    tree = ast.parse((LAUNCH / name).read_text())
    return set(next(ast.literal_eval(n.value) for n in tree.body
                    if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", None) == "ARGUMENTS"))


def test_dockerfile_copies_existing_paths():
    ins = _instructions()
    assert ins[0] == ("FROM", "ros:jazzy-ros-base")
    copies = _copies()
    assert copies
    for sources, _ in copies:
        for src in sources:
            assert glob.glob(str(ROOT / src)), f"COPY source {src} does not exist"
    # what the RUN steps use was copied before
    runs = " ".join(a for i, a in ins if i == "RUN")
    for used in ("scripts/setup.sh", "requirements/constraints.txt"):
        assert used in runs and _image_to_repo(f"/opt/dhc/{used}").is_file()
    (entry,) = [a for i, a in ins if i == "ENTRYPOINT"]
    target = yaml.safe_load(entry)[0]
    assert any(dest == target for srcs, dest in copies if srcs == ["docker/entrypoint.sh"])


def test_dockerfile_installs_the_ros_and_python_pieces():
    runs = " ".join(a for i, a in _instructions() if i == "RUN")
    for pkg in ("ros-jazzy-rclpy", "ros-jazzy-common-interfaces", "ros-jazzy-rosidl-default-generators",
                "ros-jazzy-irobot-create-msgs",
                "python3-pip", "python3-venv", "ros-jazzy-launch-ros", "ros-jazzy-ros2launch", "cmake", "g++"):
        assert re.search(rf"(^|\s){re.escape(pkg)}(\s|$)", runs), pkg
    # colcon pins exist in the constraints file the image installs them with
    constraints = (ROOT / "requirements" / "constraints.txt").read_text()
    for pkg in ("colcon-core", "colcon-ros", "colcon-cmake", "colcon-python-setup-py"):
        assert pkg in runs and re.search(rf"^{pkg}==", constraints, re.M), pkg


def test_entrypoint_is_valid_bash_and_uses_existing_launch_files():
    assert os.access(ENTRYPOINT, os.X_OK)
    subprocess.run(["bash", "-n", str(ENTRYPOINT)], check=True)
    text = ENTRYPOINT.read_text()
    for launch_file in set(re.findall(r"dhc_bringup (\w+\.launch\.py)", text)):
        assert (LAUNCH / launch_file).is_file()
    declared = _launch_arguments("robot.launch.py") | _launch_arguments("team.launch.py")
    used = set(re.findall(r"[\"' ](\w+):=", text)) | set(re.findall(r"(\w+):DHC_\w+", text))
    assert used and used <= declared, used - declared


@pytest.fixture
def fake_env(tmp_path):
    """A DHC_ROOT / ROS set-up whose ``ros2`` and ``dhc-replay`` print their arguments."""
    root = tmp_path / "dhc"
    (root / ".venv" / "bin").mkdir(parents=True)
    (root / ".venv" / "bin" / "activate").write_text("")
    (root / "ros2_ws" / "install").mkdir(parents=True)
    (root / "ros2_ws" / "install" / "setup.bash").write_text("")
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in ("ros2", "dhc-replay"):
        exe = bindir / tool
        exe.write_text(f"#!/bin/sh\necho {tool} \"$@\"\n")
        exe.chmod(0o755)
    ros_setup = tmp_path / "ros_setup.bash"
    ros_setup.write_text(f'export PATH="{bindir}:$PATH"\n')
    env = {"PATH": os.environ["PATH"], "DHC_ROOT": str(root), "DHC_ROS_SETUP": str(ros_setup)}

    def run(*args, **extra):
        return subprocess.run([str(ENTRYPOINT), *args], env={**env, **extra}, capture_output=True, text=True,
                              timeout=30)
    return run


def test_entrypoint_maps_the_environment_to_launch_arguments(fake_env):
    out = fake_env("robot", DHC_TEAM_FILE="/t.yaml", DHC_ROBOT="r2", DHC_CREATE_PORT="/dev/ttyUSB0",
                   DHC_SERVO_ID="3", DHC_CTI_PATH="/opt/x.cti", DHC_RECORD="true")
    assert out.returncode == 0, out.stderr
    argv = out.stdout.split()
    assert argv[:4] == ["ros2", "launch", "dhc_bringup", "robot.launch.py"]
    assert {"team_file:=/t.yaml", "robot:=r2", "create_port:=/dev/ttyUSB0", "servo_id:=3",
            "cti_path:=/opt/x.cti", "use_fake_hardware:=false", "record:=true",
            "run_dir:=/var/lib/dhc/run"} <= set(argv)
    assert not any(a.startswith(("servo_port:=", "bundle:=")) for a in argv)      # unset: team's values
    out = fake_env("world", DHC_TEAM_FILE="/t.yaml", DHC_USE_FAKE_HARDWARE="true", DHC_BUNDLE="/b")
    assert out.stdout.split()[:4] == ["ros2", "launch", "dhc_bringup", "team.launch.py"]
    assert {"robots:=none", "use_fake_hardware:=true", "bundle:=/b", "visualize:=true"} <= set(out.stdout.split())
    assert fake_env("replay", "/bag", "--robot", "r1").stdout.split() == ["dhc-replay", "/bag", "--robot", "r1"]
    assert fake_env("echo", "hi").stdout.strip() == "hi"
    missing = fake_env("robot", DHC_TEAM_FILE="/t.yaml")
    assert missing.returncode != 0 and "DHC_ROBOT" in missing.stderr
    missing = fake_env("world")
    assert missing.returncode != 0 and "DHC_TEAM_FILE" in missing.stderr


def test_compose_fake_team_matches_the_team_file():
    from dhc_bringup.team import load_team
    doc = yaml.safe_load(COMPOSE.read_text())
    services = doc["services"]
    entry_vars = set(re.findall(r"DHC_\w+", ENTRYPOINT.read_text()))
    team_files = set()
    for name, svc in services.items():
        build = svc["build"]
        context = (COMPOSE.parent / build["context"]).resolve()
        assert context == ROOT and (context / build["dockerfile"]).resolve() == DOCKERFILE
        assert svc["network_mode"] == "host"
        env = svc["environment"]
        assert env["ROS_DOMAIN_ID"] == "${ROS_DOMAIN_ID:-42}"           # one domain for all
        assert {k for k in env if k.startswith("DHC_")} <= entry_vars
        team_files.add(env["DHC_TEAM_FILE"])
        for vol in svc.get("volumes", []):
            src = vol.split(":")[0]
            assert src in doc.get("volumes", {}) or pathlib.Path(src).is_absolute() or (COMPOSE.parent / src).exists()
        assert svc["command"][0] in ("robot", "world")
    (team_in_image,) = team_files
    team_path = _image_to_repo(team_in_image)
    assert team_path is not None and team_path.is_file(), team_in_image
    team = load_team(team_path)
    assert team.use_fake_hardware
    robots = {svc["environment"]["DHC_ROBOT"]: n for n, svc in services.items() if svc["command"] == ["robot"]}
    assert sorted(robots) == sorted(team.robot_names)
    for name in robots.values():
        assert services[name]["depends_on"]["world"]["condition"] == "service_healthy"
        assert services[name]["environment"]["DHC_BUNDLE"].startswith(services["world"]["environment"]["DHC_RUN_DIR"])
    health = " ".join(services["world"]["healthcheck"]["test"])
    for r in team.robot_names:
        assert f"dev/{r}_" in health                                 # waits for every robot's devices


def _env_instructions():
    env = {}
    for ins, arg in _instructions():
        if ins == "ENV":
            for token in shlex.split(arg):
                key, _, value = token.partition("=")
                env[key] = value
    return env


def _shared_memory_disabled(profile):
    """The default participant profile of a Fast DDS XML file uses only UDP transports."""
    import xml.etree.ElementTree as ET
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(profile).getroot()
    kinds = {d.findtext("f:transport_id", namespaces=ns): d.findtext("f:type", namespaces=ns)
             for d in root.iterfind(".//f:transport_descriptor", ns)}
    (participant,) = [p for p in root.iterfind("f:participant", ns) if p.get("is_default_profile") == "true"]
    rtps = participant.find("f:rtps", ns)
    used = [t.text for t in rtps.iterfind("f:userTransports/f:transport_id", ns)]
    return rtps.findtext("f:useBuiltinTransports", namespaces=ns) == "false" and bool(used) \
        and all(kinds.get(t) in ("UDPv4", "UDPv6") for t in used)


def test_compose_lets_dds_data_flow_between_containers():
    """Separate /dev/shm per container: shared memory off (Fast DDS profile) or `ipc: host`."""
    services = yaml.safe_load(COMPOSE.read_text())["services"]
    for name, svc in services.items():
        env = svc["environment"]
        # rmw_fastrtps ignores the profile's transports with a LOCALHOST range (and re-enables SHM)
        assert env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET") != "LOCALHOST", name
        assert str(env.get("ROS_LOCALHOST_ONLY", "0")) != "1", name
        if svc.get("ipc") == "host":
            continue
        assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp", name
        profile = _image_to_repo(env["FASTRTPS_DEFAULT_PROFILES_FILE"])
        assert profile is not None and profile.is_file(), name
        assert _shared_memory_disabled(profile), profile
    assert _shared_memory_disabled(DOCKER / "fastdds_udp_only.xml")


def test_shared_memory_check_is_not_vacuous(tmp_path):
    shm = (DOCKER / "fastdds_udp_only.xml").read_text().replace("<type>UDPv4</type>", "<type>SHM</type>")
    (tmp_path / "shm.xml").write_text(shm)
    assert not _shared_memory_disabled(tmp_path / "shm.xml")
    builtin = (DOCKER / "fastdds_udp_only.xml").read_text().replace(">false<", ">true<")
    (tmp_path / "builtin.xml").write_text(builtin)
    assert not _shared_memory_disabled(tmp_path / "builtin.xml")


#: What the interpreter of `ros2 launch` (system Python of a full install) has besides the stdlib.
SYSTEM_PYTHON = {"yaml", "launch", "launch_ros", "ament_index_python"}
#: Workspace modules the launch files import (installed into the workspace, seen by any Python).
LAUNCH_PATH = [LAUNCH / "robot.launch.py", LAUNCH / "team.launch.py",
               ROOT / "ros2_ws/src/dhc_bringup/dhc_bringup/launch_support.py",
               ROOT / "ros2_ws/src/dhc_bringup/dhc_bringup/team.py",
               ROOT / "ros2_ws/src/dhc_bringup/dhc_bringup/mission_setup.py",
               ROOT / "ros2_ws/src/dhc_recorder/dhc_recorder/launch_spec.py",
               ROOT / "ros2_ws/src/dhc_visualization/dhc_visualization/launch_spec.py"]


def test_launch_path_imports_only_what_the_system_python_has():
    """Module-level imports of the launch files and their helpers: stdlib, PyYAML, launch, the
    workspace; planner_core only lazily (used where importable, else dhc-plan)."""
    import sys
    for path in LAUNCH_PATH:
        tree = ast.parse(path.read_text())
        for node in tree.body:
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
            for name in names:
                top = name.split(".")[0]
                assert top in sys.stdlib_module_names or top in SYSTEM_PYTHON or top.startswith("dhc_"), \
                    f"{path.name} imports {name} at module level"
                assert top not in ("dhc_hardware",), path


def test_image_gives_the_launch_path_the_venv_dhc_plan():
    env = _env_instructions()
    assert env["DHC_PLAN"] == "/opt/dhc/.venv/bin/dhc-plan"
    runs = " ".join(a for i, a in _instructions() if i == "RUN")
    assert "python3 -m venv --system-site-packages .venv" in runs            # in WORKDIR /opt/dhc
    assert ("WORKDIR", "/opt/dhc") in _instructions()
    pyproject = (ROOT / "planner_core" / "pyproject.toml").read_text()
    assert re.search(r'^dhc-plan = "planner_core\.cli:main"$', pyproject, re.M)
    assert any(dest == "/opt/dhc/docker/fastdds_udp_only.xml" for srcs, dest in _copies()
               if srcs == ["docker/fastdds_udp_only.xml"])
