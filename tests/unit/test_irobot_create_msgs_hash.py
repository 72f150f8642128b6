"""Our irobot_create_msgs subset has the type hashes of the released package, so that a real
Create 3 and the bridge agree on the types (rmw compares RIHS01 hashes in discovery)."""
import json
import pathlib

import pytest

#: RIHS01 hashes of iRobotEducation/irobot_create_msgs 2.1.0 (tag 2.1.0, commit a4b9440,
#: branch humble; the released version), computed from upstream's own .msg files with
#: rosidl_adapter + rosidl_generator_type_description 4.6.6 (Jazzy) by
#: scripts/type_hashes_from_msgs.py. iRobot does not publish the hashes themselves.
UPSTREAM_HASHES = {
    "HazardDetection": "RIHS01_ca2fe36a5bcf9c309e62060716d6ea354ee477686dac2ec089f7c91f2f30d8e6",
    "HazardDetectionVector": "RIHS01_90913822b0a9155a64b12352ba73b2ca9248d73874ebf7700ed277b2dca57edd",
    "DockStatus": "RIHS01_34ecea6599a01ad532400408b71cb54be1c1617b50ed529090abc1c70b4c9fa1",
    "KidnapStatus": "RIHS01_cde2aa4e4513ac81d1651e583d89dda334632e775eb1c2f59335d1cc8d0efb04",
}
#: Upstream's constants of HazardDetection.type (not part of the hash; checked separately).
HAZARD_TYPES = {"BACKUP_LIMIT": 0, "BUMP": 1, "CLIFF": 2, "STALL": 3, "WHEEL_DROP": 4, "OBJECT_PROXIMITY": 5}


def _type_json(name):
    from ament_index_python.packages import get_package_share_directory
    path = pathlib.Path(get_package_share_directory("irobot_create_msgs")) / "msg" / f"{name}.json"
    return json.loads(path.read_text())


@pytest.mark.parametrize("name", sorted(UPSTREAM_HASHES))
def test_generated_type_hash_matches_the_released_package(name):
    doc = _type_json(name)
    own = doc["type_hashes"][0]
    assert own["type_name"] == f"irobot_create_msgs/msg/{name}"
    assert own["hash_string"] == UPSTREAM_HASHES[name]


def test_nested_types_hash_like_the_installed_std_msgs():
    """HazardDetectionVector's hash covers std_msgs/Header and HazardDetection: the referenced
    hashes are the installed ones."""
    from ament_index_python.packages import get_package_share_directory
    doc = _type_json("HazardDetectionVector")
    refs = {h["type_name"]: h["hash_string"] for h in doc["type_hashes"][1:]}
    assert refs["irobot_create_msgs/msg/HazardDetection"] == UPSTREAM_HASHES["HazardDetection"]
    header = json.loads((pathlib.Path(get_package_share_directory("std_msgs")) / "msg" / "Header.json").read_text())
    assert refs["std_msgs/msg/Header"] == header["type_hashes"][0]["hash_string"]


def test_python_types_have_upstream_fields_and_constants():
    from irobot_create_msgs.msg import DockStatus, HazardDetection, HazardDetectionVector, KidnapStatus
    assert HazardDetection.get_fields_and_field_types() == {"header": "std_msgs/Header", "type": "uint8"}
    assert HazardDetectionVector.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "detections": "sequence<irobot_create_msgs/HazardDetection>"}
    assert DockStatus.get_fields_and_field_types() == {"header": "std_msgs/Header", "dock_visible": "boolean",
                                                       "is_docked": "boolean"}
    assert KidnapStatus.get_fields_and_field_types() == {"header": "std_msgs/Header", "is_kidnapped": "boolean"}
    assert {k: getattr(HazardDetection, k) for k in HAZARD_TYPES} == HAZARD_TYPES


def test_bridge_constants_match_the_message_constants():
    from irobot_create_msgs.msg import HazardDetection

    from dhc_hardware import create3
    assert create3.HAZARD_BUMP == HazardDetection.BUMP and create3.HAZARD_CLIFF == HazardDetection.CLIFF
    assert create3.HAZARD_WHEEL_DROP == HazardDetection.WHEEL_DROP and create3.HAZARD_STALL == HazardDetection.STALL
    assert create3.HAZARD_BACKUP_LIMIT == HazardDetection.BACKUP_LIMIT
    assert create3.HAZARD_OBJECT_PROXIMITY == HazardDetection.OBJECT_PROXIMITY
