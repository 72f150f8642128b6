"""docker/fastdds_udp_only.xml makes DDS data flow between processes with separate /dev/shm.

Two containers of docker/compose.fake-team.yaml share the host network but not /dev/shm.
Here each of two rclpy processes (a publisher and a subscriber, Fast DDS of the ROS
wheels) runs in its own mount namespace with a private tmpfs on /dev/shm
(``unshare -rm``), on the host network like the containers:

* with Fast DDS' default transports the subscriber discovers the publisher but receives
  nothing (the failure the compose file had);
* with the profile (FASTRTPS_DEFAULT_PROFILES_FILE) messages arrive and neither process
  creates a shared-memory segment;
* ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST brings shared memory back over the profile
  (why the compose file must not set it).
"""
import json
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from domain_lease import DomainLease

ROOT = pathlib.Path(__file__).resolve().parents[2]
PROFILE = ROOT / "docker" / "fastdds_udp_only.xml"

PEER = r"""
import json, os, sys, time
import rclpy
from std_msgs.msg import String
role, discover_s, data_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("dhc_shm_probe_" + role)
out = {"role": role}
if role == "pub":
    pub = node.create_publisher(String, "/dhc_shm_probe", 10)
    t_end = time.monotonic() + discover_s + data_s + 10.0
    while time.monotonic() < t_end and not os.path.exists(sys.argv[4]):
        pub.publish(String(data="x" * 64))
        rclpy.spin_once(node, timeout_sec=0.05)
else:
    got = []
    node.create_subscription(String, "/dhc_shm_probe", lambda m: got.append(m.data), 10)
    t_end = time.monotonic() + discover_s
    while time.monotonic() < t_end and node.count_publishers("/dhc_shm_probe") == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    out["discovered"] = node.count_publishers("/dhc_shm_probe") > 0
    t_end = time.monotonic() + data_s
    while time.monotonic() < t_end and not got:
        rclpy.spin_once(node, timeout_sec=0.05)
    out["received"] = len(got)
out["shm_segments"] = sorted(f for f in os.listdir("/dev/shm") if f.startswith(("fastrtps", "fast_datasharing")))
print(json.dumps(out), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def _private_shm_available():
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs tmpfs /dev/shm"],
                           capture_output=True, timeout=30)
    return probe.returncode == 0


pytestmark = pytest.mark.skipif(not _private_shm_available(),
                                reason="needs unprivileged user + mount namespaces (unshare -rm)")


@pytest.fixture
def domain():
    lease = DomainLease()
    yield lease.domain_id
    lease.release()


def _exchange(tmp_path, domain, profile=None, localhost=False, data_s=5.0):
    script = tmp_path / "peer.py"
    script.write_text(PEER)
    stop = tmp_path / "stop"
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "FASTRTPS_DEFAULT_PROFILES_FILE",
                        "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")}
    env.update(ROS_DOMAIN_ID=str(domain), RMW_IMPLEMENTATION="rmw_fastrtps_cpp")
    if profile:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    if localhost:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

    def peer(role):
        cmd = f"mount -t tmpfs tmpfs /dev/shm && exec {sys.executable} {script} {role} 30 {data_s} {stop}"
        return subprocess.Popen(["unshare", "-rm", "sh", "-c", cmd], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    pub = peer("pub")
    try:
        sub = peer("sub")
        sub_out, sub_err = sub.communicate(timeout=120)
        assert sub.returncode == 0, sub_err
    finally:
        stop.touch()
        pub_out, pub_err = pub.communicate(timeout=60)
    assert pub.returncode == 0, pub_err
    return json.loads(sub_out.strip().splitlines()[-1]), json.loads(pub_out.strip().splitlines()[-1])


def test_default_transports_discover_but_carry_no_data(tmp_path, domain):
    sub, pub = _exchange(tmp_path, domain)
    assert sub["discovered"] and sub["received"] == 0
    assert sub["shm_segments"] and pub["shm_segments"]         # each side has its own shm segments


def test_udp_only_profile_carries_the_data_without_shared_memory(tmp_path, domain):
    sub, pub = _exchange(tmp_path, domain, profile=PROFILE, data_s=20.0)
    assert sub["discovered"] and sub["received"] >= 1
    assert sub["shm_segments"] == [] and pub["shm_segments"] == []


def test_localhost_discovery_range_brings_shared_memory_back(tmp_path, domain):
    sub, pub = _exchange(tmp_path, domain, profile=PROFILE, localhost=True, data_s=0.5)
    assert sub["discovered"]
    assert sub["shm_segments"] and pub["shm_segments"]
