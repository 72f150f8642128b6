"""Nothing but the Create 3 code paths needs irobot_create_msgs: a Create 2 team imports,
plans its nodes and builds its fake world without it."""
import json


def test_serial_base_code_paths_do_not_import_irobot_create_msgs(run_python, tmp_path):
    code = f"""
import sys, json
import dhc_bringup.team as t, dhc_bringup.launcher, dhc_bringup.mission
import dhc_create_driver.create_driver_node, dhc_fake_world.fake_world_node
import dhc_hardware.create3
team = t.load_team({str(tmp_path / 'team.yaml')!r})
specs = t.node_specs(team, {str(tmp_path / 'b')!r}, {str(tmp_path / 'r')!r})
print(json.dumps({{"loaded": sorted(m for m in sys.modules if m.startswith("irobot_create_msgs")),
                   "nodes": sorted({{s.executable for s in specs}})}}))
"""
    (tmp_path / "team.yaml").write_text(
        "scenario: vii-lab\nrobots:\n  - {name: r1, start_pose: [0.0, 0.0, 0.0]}\n")
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["loaded"] == []
    assert "create_driver" in out["nodes"] and "create3_bridge" not in out["nodes"]


def test_workspace_packages_depend_on_irobot_create_msgs_only_where_create3_code_lives(repo_root):
    import xml.etree.ElementTree as ET
    users = set()
    for xml in (repo_root / "ros2_ws" / "src").glob("*/package.xml"):
        root = ET.parse(xml).getroot()
        deps = {e.text for e in root if e.tag.endswith("depend")}
        if "irobot_create_msgs" in deps:
            users.add(root.find("name").text)
    assert users == {"dhc_create3_bridge", "dhc_fake_world"}
    cmake = (repo_root / "ros2_ws" / "src" / "dhc_interfaces" / "CMakeLists.txt").read_text()
    assert "irobot_create_msgs" not in cmake           # build-time: nothing needs the types


def test_setup_skips_our_subset_where_the_underlay_has_the_released_package(repo_root, tmp_path):
    import os
    import subprocess
    script = repo_root / "scripts" / "underlay_package_prefix.sh"
    released = tmp_path / "opt_ros_jazzy"
    (released / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (released / "share" / "ament_index" / "resource_index" / "packages" / "irobot_create_msgs").touch()
    ours = repo_root / "ros2_ws" / "install" / "irobot_create_msgs"

    def run(path):
        return subprocess.run([str(script), "irobot_create_msgs"], capture_output=True, text=True,
                              env={**os.environ, "AMENT_PREFIX_PATH": path})
    found = run(f"{ours}:{tmp_path / 'nothing'}:{released}")
    assert found.returncode == 0 and found.stdout.strip() == str(released)
    assert run(f"{ours}:{tmp_path / 'nothing'}").returncode == 1          # only our own copy: build it
    assert run("").returncode == 1
    setup = (repo_root / "scripts" / "setup.sh").read_text()
    assert "for pkg in irobot_create_msgs tf2_msgs; do" in setup
    assert 'underlay_package_prefix.sh "$pkg"' in setup and '--packages-skip "${skipped[@]}"' in setup
