"""One composed robot (team file ``composition: robot``) on fake hardware, over real DDS:
the seven nodes of r1 run in ONE process with their usual names in /r1, with their
parameters, the lifecycle manager (in the same process) brings both drivers to
``active``, the drivers publish, the stereo capture service answers with a pair, and a
killed container is reported as the robot's death. Not a mission: no task is run."""
import re
import signal

import pytest
import yaml

from rosutil import spin_until

ROBOT_NODES = {"create_driver", "servo_driver", "stereo_driver", "triangulation_kf", "navigator",
               "auction_coordinator", "lifecycle_manager"}


@pytest.fixture(scope="module")
def lab_bundle(tmp_path_factory):
    from planner_core.bundle import build_bundle
    from planner_core.scenario import load_scenario
    out = tmp_path_factory.mktemp("bundle") / "lab"
    build_bundle(load_scenario("vii-lab"), out, workers=1, progress=False)
    return out


def _call(ros, client, request, timeout=30.0):
    assert client.wait_for_service(timeout_sec=timeout), client.srv_name
    fut = client.call_async(request)
    assert spin_until(ros, fut.done, timeout), client.srv_name
    return fut.result()


def test_composed_robot_on_fake_hardware(ros, tmp_path, lab_bundle):
    from dhc_bringup import team as team_mod
    from dhc_bringup.launcher import Supervisor
    from lifecycle_msgs.srv import GetState
    from nav_msgs.msg import Odometry
    from rcl_interfaces.srv import GetParameters
    from sensor_msgs.msg import Image, JointState
    from std_srvs.srv import Trigger

    # a test run started as a background job inherits SIGINT ignored; the nodes need it
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    team_file = tmp_path / "team.yaml"
    team_file.write_text(yaml.safe_dump({
        "name": "one", "bundle": str(lab_bundle), "use_fake_hardware": True, "lifecycle_manager": True,
        "composition": "robot", "parameters": ["robot.yaml"],
        "robots": [{"name": "r1", "start_pose": [-0.35, 0.95, -1.5708],
                    "parameters": {"navigator": {"max_speed_mps": 0.21}}}]}))
    team = team_mod.load_team(team_file)
    run = tmp_path / "run"
    sup = Supervisor(team_mod.node_specs(team, lab_bundle, run), run, composition=team.composition).start()
    log = run / "logs" / "r1__robot_container.log"
    try:
        assert [n.label for n in sup.nodes] == ["/fake_world", "/r1/robot_container"]

        def names():
            return {n for n, ns in ros.get_node_names_and_namespaces() if ns == "/r1"}
        assert spin_until(ros, lambda: names() >= ROBOT_NODES, 120), (names(), log.read_text()[-3000:])
        assert sup.alive("/r1") == ["/r1/robot_container"]          # seven nodes, one process

        # lifecycle: the manager, in the same process, brought both drivers up
        for node in ("create_driver", "servo_driver"):
            client = ros.create_client(GetState, f"/r1/{node}/get_state")
            assert spin_until(ros, lambda: _call(ros, client, GetState.Request()).current_state.label
                              == "active", 90), (node, log.read_text()[-3000:])

        # topics of the drivers, under the robot's namespace
        odom, joints, images = [], [], []
        ros.create_subscription(Odometry, "/r1/odom", odom.append, 10)
        ros.create_subscription(JointState, "/r1/joint_states", joints.append, 10)
        ros.create_subscription(Image, "/r1/stereo/left/image_raw", images.append, 5)
        assert spin_until(ros, lambda: len(odom) > 5 and len(joints) > 5, 30)
        assert odom[-1].header.frame_id.endswith("odom")

        # parameters: the team file's override and the mission's own, per node
        params = ros.create_client(GetParameters, "/r1/navigator/get_parameters")
        res = _call(ros, params, GetParameters.Request(names=["max_speed_mps", "robot_id"]))
        assert res.values[0].double_value == pytest.approx(0.21) and res.values[1].string_value == "r1"
        params = ros.create_client(GetParameters, "/r1/triangulation_kf/get_parameters")
        res = _call(ros, params, GetParameters.Request(names=["mount_tilt_rad"]))
        assert res.values[0].double_value == pytest.approx(0.2)     # robot.yaml (default 0)

        # the stereo driver renders a pair on request (it waits for the world's truth in
        # one executor thread while the truth callbacks run in another)
        capture = ros.create_client(Trigger, "/r1/stereo/capture")
        assert spin_until(ros, lambda: _call(ros, capture, Trigger.Request()).success, 60), log.read_text()[-2000:]
        assert spin_until(ros, lambda: images, 10)
        assert (images[-1].width, images[-1].height, images[-1].encoding) == (54, 43, "bgr8")

        text = log.read_text()
        # node-tagged lines of several nodes in one log: the lifecycle manager's transitions
        # (checked above) are there, and every tag names one of the robot's nodes (what the
        # others log depends on timing: the drivers log only warnings, the navigator its
        # first task)
        tags = set(re.findall(r"\[r1\.([a-z_]+)\]", text))
        assert "lifecycle_manager" in tags and len(tags) >= 2, tags
        assert tags <= ROBOT_NODES, tags
        assert not (run / "logs" / "r1__navigator.log").exists()

        # a crash of the container is the robot's death
        sup.kill_namespace("/r1")
        assert spin_until(ros, lambda: sup.alive("/r1") == [], 10)
        assert sup.deaths == [("/r1/robot_container", -signal.SIGKILL)]
        assert sup.alive() == ["/fake_world"]
    finally:
        sup.stop(grace_s=10.0)
        signal.signal(signal.SIGINT, previous)
