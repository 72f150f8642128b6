"""lifecycle_manager over real DDS: brings servo_driver up (retrying while its port is missing),
reports a node that does not exist, and shuts down / starts up on request."""
import time

from rosutil import spin_until


def spin_until_quiet(ros, received, quiet_s, timeout_s):
    """Spin until ``received`` (a list that callbacks append to) has not grown for ``quiet_s``."""
    deadline = time.monotonic() + timeout_s
    last_len, last_change = len(received), time.monotonic()
    while time.monotonic() < deadline:
        spin_until(ros, lambda: False, 0.05)
        if len(received) != last_len:
            last_len, last_change = len(received), time.monotonic()
        elif time.monotonic() - last_change >= quiet_s:
            return True
    return False


def _call(ros, client, request, timeout=10.0):
    assert client.wait_for_service(timeout_sec=timeout)
    fut = client.call_async(request)
    assert spin_until(ros, fut.done, timeout)
    return fut.result()


def test_manager_brings_the_servo_driver_up_and_down(ros, start_node, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from dhc_hardware.servo.simulator import ServoSimulator
    from lifecycle_msgs.srv import GetState
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    port = tmp_path / "servo"
    driver = start_node("dhc_servo_driver", "servo_driver", "/r1",
                        {"port": str(port), "autostart": False}, tmp_path)
    manager = start_node("dhc_lifecycle_manager", "lifecycle_manager", "/r1",
                         {"node_names": "[servo_driver, ghost]", "check_period_s": 0.2,
                          "retry_period_s": 0.5, "wait_for_node_s": 1.0}, tmp_path)
    js, diags = [], []
    ros.create_subscription(JointState, "/r1/joint_states", js.append, 10)
    names = set()
    ros.create_subscription(DiagnosticArray, "/diagnostics",
                            lambda m: (diags.append({s.hardware_id: (s.level, s.message) for s in m.status}),
                                       names.update(s.name for s in m.status)), 10)
    get_state = ros.create_client(GetState, "/r1/servo_driver/get_state")

    # no servo on the port yet: configure fails and is retried, nothing is published
    assert spin_until(ros, lambda: manager.log().count("configure failed") >= 2, 20), manager.log()
    assert _call(ros, get_state, GetState.Request()).current_state.label == "unconfigured"
    assert js == []
    from std_msgs.msg import Float64
    pan = ros.create_publisher(Float64, "/r1/pan/command", 10)
    with ServoSimulator(link_path=str(port)) as sim:
        assert spin_until(ros, lambda: len(js) > 3, 20), manager.log() + driver.log()
        assert _call(ros, get_state, GetState.Request()).current_state.label == "active"
        ours = lambda: [d for d in diags if "ghost" in d]            # the manager's, not the driver's
        assert spin_until(ros, lambda: ours() and ours()[-1]["servo_driver"][1] == "active", 10), diags[-3:]
        last = ours()[-1]
        assert last["servo_driver"] == (b"\x00", "active")
        assert last["ghost"] == (b"\x02", "not answering")
        # /diagnostics is shared by the team: the robot is in every status name
        wanted = {"r1/lifecycle_manager: servo_driver", "r1/lifecycle_manager: ghost", "r1/servo_driver: pan servo"}
        assert spin_until(ros, lambda: wanted <= names, 10), sorted(names)

        res = _call(ros, ros.create_client(Trigger, "/r1/lifecycle_manager/shutdown"), Trigger.Request())
        assert res.success and "ghost, servo_driver" in res.message                # reverse order
        assert spin_until(ros, lambda: _call(ros, get_state, GetState.Request()).current_state.label
                          == "inactive", 10)
        assert spin_until_quiet(ros, js, quiet_s=1.0, timeout_s=20)   # in-flight messages drained
        n = len(js)
        spin_until(ros, lambda: False, 1.0)
        assert len(js) == n                                    # an inactive driver publishes nothing
        before = sim.angle()
        pan.publish(Float64(data=before + 0.8))
        assert spin_until(ros, lambda: "while the driver is not active; dropped" in driver.log(), 20)
        assert abs(sim.angle() - before) < 1e-3                 # ... and does not move

        _call(ros, ros.create_client(Trigger, "/r1/lifecycle_manager/startup"), Trigger.Request())
        assert spin_until(ros, lambda: len(js) > n + 3, 10), manager.log()
    assert manager.alive() and driver.alive()
