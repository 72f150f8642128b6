"""Print the RIHS01 type hashes of .msg files, computed with rosidl's own tools.

Used once to derive the expected hashes in tests/unit/test_irobot_create_msgs_hash.py
from the upstream irobot_create_msgs files (iRobot does not publish the hashes):

    git clone -b humble https://github.com/iRobotEducation/irobot_create_msgs /tmp/icm
    scripts/in-env python scripts/type_hashes_from_msgs.py irobot_create_msgs \
        /tmp/icm/msg/HazardDetection.msg /tmp/icm/msg/HazardDetectionVector.msg ...

The .msg files are converted with rosidl_adapter and hashed with
rosidl_generator_type_description, as a colcon build does; dependencies (std_msgs,
builtin_interfaces) are read from the sourced install's share/<pkg>/msg/*.json.
"""
import json
import os
import pathlib
import shutil
import sys
import tempfile


def main(argv):
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_generator_type_description import generate_type_hash
    package, files = argv[0], [pathlib.Path(f).resolve() for f in argv[1:]]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        pkg_dir = tmp / "src" / package
        (pkg_dir / "msg").mkdir(parents=True)
        for f in files:
            shutil.copy(f, pkg_dir / "msg" / f.name)
        idl_tuples = []
        for f in files:
            convert_msg_to_idl(pkg_dir, package, pathlib.Path("msg") / f.name, tmp / "idl" / "msg")
            idl_tuples.append(f"{tmp / 'idl'}:msg/{f.stem}.idl")
        includes = []
        for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(":"):
            share = pathlib.Path(prefix) / "share"
            for dep in ("std_msgs", "builtin_interfaces"):
                if (share / dep / "msg").is_dir():
                    includes.append(f"{dep}:{share / dep}")
        args = tmp / "args.json"
        args.write_text(json.dumps({"package_name": package, "output_dir": str(tmp / "out"),
                                    "idl_tuples": idl_tuples, "include_paths": includes}))
        generate_type_hash(str(args))
        for f in files:
            doc = json.loads((tmp / "out" / "msg" / f"{f.stem}.json").read_text())
            print(doc["type_hashes"][0]["type_name"], doc["type_hashes"][0]["hash_string"])


if __name__ == "__main__":
    main(sys.argv[1:])
