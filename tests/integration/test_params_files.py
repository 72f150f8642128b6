"""Every shipped params file goes through rcl's own YAML parser (rcl_yaml_param_parser, in the
wheels), and a node started with it gets exactly the declared defaults; out-of-range values
are refused at start-up with a clear error.

Each file is handed to ``rclpy.init(args=['--ros-args', '--params-file', path])`` in a fresh
Context (rcl parses it there and refuses a bad file with "Couldn't parse params file"), then
a node of the file's name in a robot namespace is created with that context and its overrides
are compared with the node's ``PARAMETERS`` table.
"""
import importlib.util
import math
import pathlib

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("gen_node_docs", ROOT / "scripts" / "gen_node_docs.py")
gen = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gen)
BRINGUP_CONFIG = ROOT / "ros2_ws" / "src" / "dhc_bringup" / "config"


def rcl_overrides(path, node_name, namespace="/r1"):
    """``{name: value}`` rcl gives node ``namespace/node_name`` from the params file ``path``."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(args=["--ros-args", "--params-file", str(path)], context=ctx)
    try:
        node = rclpy.create_node(node_name, namespace=namespace, context=ctx,
                                 automatically_declare_parameters_from_overrides=True)
        try:
            return {k: p.value for k, p in node.get_parameters_by_prefix("").items()
                    if k not in ("use_sim_time", "start_type_description_service")}
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def _same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, float) and isinstance(b, float) and (a == b or (math.isnan(a) and math.isnan(b)))
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("package,node", gen.NODES)
def test_shipped_config_is_a_params_file_with_the_declared_defaults(package, node, ros_domain):
    params = gen.load(package, node)
    path = gen.SRC / package / "config" / f"{node}.yaml"
    got = rcl_overrides(path, node)
    want = {k: e[0] for k, e in params.items()}
    assert set(got) == set(want)
    bad = {k: (got[k], want[k]) for k in want if not _same(got[k], want[k])}
    assert not bad, f"rcl read other values (or types) than the declared defaults: {bad}"


def test_shipped_config_applies_in_any_namespace_and_only_to_its_node(ros_domain):
    path = gen.SRC / "dhc_navigation" / "config" / "navigator.yaml"
    assert rcl_overrides(path, "navigator", "/robot7/deep")["max_speed_mps"] == 0.2
    assert rcl_overrides(path, "other_node") == {}


def test_a_plain_mapping_is_refused_by_rcl(tmp_path, ros_domain):
    """What config/<node>.yaml used to be: rcl refuses it (the failure this test guards)."""
    import rclpy
    from rclpy.context import Context
    bad = tmp_path / "old.yaml"
    bad.write_text("create_driver:\n  port: /dev/x\n")
    with pytest.raises(Exception, match="Cannot have a value before ros__parameters"):
        rclpy.init(args=["--ros-args", "--params-file", str(bad)], context=Context())


def test_team_parameter_file_robot_yaml_is_a_params_file(ros_domain):
    from dhc_bringup.team import _load_parameter_file
    path = BRINGUP_CONFIG / "robot.yaml"
    mine = _load_parameter_file(path, "parameters[0]")        # what the team loader reads
    assert mine["navigator"]["max_speed_mps"] == 0.25
    for node, values in mine.items():
        assert rcl_overrides(path, node, "/r2") == values, node


def test_run_params_files_after_the_defaults_win(tmp_path, ros_domain):
    """The launcher's order: shipped defaults, then the run's file; rcl lets the later one win."""
    import rclpy
    from rclpy.context import Context

    from dhc_bringup import launch_support
    from dhc_bringup.team import NodeSpec
    spec = NodeSpec("dhc_navigation", "navigator", "navigator", "/r1", {"max_speed_mps": 0.15, "robot_id": "r1"})
    files = launch_support.params_files(spec, tmp_path)
    assert yaml.safe_load(files[0].read_text())["/**/navigator"]["ros__parameters"]["max_speed_mps"] == 0.2
    ctx = Context()
    rclpy.init(args=["--ros-args"] + [a for f in files for a in ("--params-file", str(f))], context=ctx)
    try:
        node = rclpy.create_node("navigator", namespace="/r1", context=ctx,
                                 automatically_declare_parameters_from_overrides=True)
        assert node.get_parameter("max_speed_mps").value == 0.15         # the run's value
        assert node.get_parameter("heading_kp").value == 2.0             # the shipped default
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
