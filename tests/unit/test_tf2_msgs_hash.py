"""The tf2_msgs/TFMessage we build where the released package is absent (pip wheels) has the
released type hash, so /tf and /tf_static interoperate with every real TF tool (rmw
compares RIHS01 hashes in discovery); on a full install the released package is used."""
import json
import os
import pathlib
import subprocess

#: RIHS01 hash of tf2_msgs/msg/TFMessage on ROS 2 Jazzy, as `ros2 topic info /tf --verbose`
#: prints it for robot_state_publisher and amcl on Jazzy installs (the hash is the same
#: in every release since Iron: the definition has not changed).
RELEASED_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def _share(pkg):
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory(pkg))


def test_generated_type_hash_matches_the_released_package():
    doc = json.loads((_share("tf2_msgs") / "msg" / "TFMessage.json").read_text())
    own = doc["type_hashes"][0]
    assert own["type_name"] == "tf2_msgs/msg/TFMessage"
    assert own["hash_string"] == RELEASED_HASH
    refs = {h["type_name"]: h["hash_string"] for h in doc["type_hashes"][1:]}
    ts = json.loads((_share("geometry_msgs") / "msg" / "TransformStamped.json").read_text())
    assert refs["geometry_msgs/msg/TransformStamped"] == ts["type_hashes"][0]["hash_string"]


def test_python_type_has_the_upstream_field():
    from tf2_msgs.msg import TFMessage
    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}


def test_msg_file_is_the_upstream_definition(repo_root):
    msg = repo_root / "ros2_ws" / "src" / "tf2_msgs" / "msg" / "TFMessage.msg"
    lines = [ln.strip() for ln in msg.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines == ["geometry_msgs/TransformStamped[] transforms"]


def test_setup_skips_our_subsets_where_the_underlay_has_the_released_packages(repo_root, tmp_path):
    script = repo_root / "scripts" / "underlay_package_prefix.sh"
    released = tmp_path / "opt_ros_jazzy"
    (released / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (released / "share" / "ament_index" / "resource_index" / "packages" / "tf2_msgs").touch()
    ours = repo_root / "ros2_ws" / "install" / "tf2_msgs"
    found = subprocess.run([str(script), "tf2_msgs"], capture_output=True, text=True,
                           env={**os.environ, "AMENT_PREFIX_PATH": f"{ours}:{released}"})
    assert found.returncode == 0 and found.stdout.strip() == str(released)
    alone = subprocess.run([str(script), "tf2_msgs"], capture_output=True, text=True,
                           env={**os.environ, "AMENT_PREFIX_PATH": str(ours)})
    assert alone.returncode == 1
    setup = (repo_root / "scripts" / "setup.sh").read_text()
    assert "for pkg in irobot_create_msgs tf2_msgs; do" in setup
    assert 'underlay_package_prefix.sh "$pkg"' in setup and '--packages-skip "${skipped[@]}"' in setup
