"""dhc_launch's command line on a real node: the package's shipped config/<node>.yaml, then the
run's params file; the node starts with the run's values over the shipped defaults, and its
parameter descriptors carry the ranges and read-only flags."""
import signal

from rosutil import get_parameter, spin_until


def test_node_started_by_the_launcher_gets_defaults_then_the_run_values(ros, tmp_path):
    from rcl_interfaces.srv import DescribeParameters

    from dhc_bringup import launcher
    from dhc_bringup.team import NodeSpec
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)   # nodes start with SIGINT's default
    spec = NodeSpec("dhc_create3_bridge", "create3_bridge", "create3_bridge", "/r1",
                    {"max_speed_mps": 0.2, "robot_qos_depth": 3})
    sup = launcher.Supervisor([spec], tmp_path / "run").start()
    try:
        cmd = " ".join(sup.nodes[0].process.args)
        assert "config/create3_bridge.yaml --params-file" in cmd and cmd.endswith("r1__create3_bridge.yaml")
        assert get_parameter(ros, "/r1/create3_bridge", "max_speed_mps", timeout_s=60) == 0.2   # run file
        assert get_parameter(ros, "/r1/create3_bridge", "robot_qos_depth") == 3
        assert get_parameter(ros, "/r1/create3_bridge", "deadman_timeout_s") == 0.2              # shipped default
        client = ros.create_client(DescribeParameters, "/r1/create3_bridge/describe_parameters")
        assert spin_until(ros, client.service_is_ready, 10)
        future = client.call_async(DescribeParameters.Request(names=["max_speed_mps", "robot_qos_depth"]))
        assert spin_until(ros, future.done, 10)
        speed, depth = future.result().descriptors
        assert not speed.read_only and speed.floating_point_range[0].to_value == 0.306
        assert depth.read_only and (depth.integer_range[0].from_value, depth.integer_range[0].to_value) == (1, 1000)
        assert sup.alive() == ["/r1/create3_bridge"]
    finally:
        codes = sup.stop()
        signal.signal(signal.SIGINT, previous)
    assert codes == {"/r1/create3_bridge": 0}
