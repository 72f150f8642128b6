"""dhc_ros_util.declare_parameters: descriptors with ranges and read_only, start-up values
checked against the ranges, runtime sets applied through the node's hook or refused."""
import pytest

from dhc_ros_util import ParameterError, declare_parameters, parameter_descriptor

SPECS = {
    "gain": (2.0, "a gain [1/s]", {"range": (0.0, 10.0), "dynamic": True}),
    "limit": (0.3, "a limit [m/s]", {"range": (0.01, 0.5), "dynamic": True}),
    "depth": (5, "a queue depth [messages]", {"range": (1, 100)}),
    "name": ("x", "a name"),
}


@pytest.fixture
def make_node(ros_domain):
    import rclpy
    from rclpy.context import Context
    made = []

    def make(overrides=(), apply=None):
        ctx = Context()
        rclpy.init(args=["--ros-args", *[a for k, v in overrides for a in ("-p", f"{k}:={v}")]], context=ctx)
        node = rclpy.create_node("subject", context=ctx)
        made.append((node, ctx))
        return node, declare_parameters(node, SPECS, apply=apply)

    yield make
    for node, ctx in made:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_descriptors_carry_ranges_and_read_only():
    d = parameter_descriptor("limit", SPECS["limit"])
    assert not d.read_only and d.floating_point_range[0].from_value == 0.01 and d.floating_point_range[0].to_value == 0.5
    d = parameter_descriptor("depth", SPECS["depth"])
    assert d.read_only and (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 100)
    assert parameter_descriptor("name", SPECS["name"]).read_only
    with pytest.raises(ValueError, match="outside its range"):
        parameter_descriptor("bad", (7.0, "x", {"range": (0.0, 1.0)}))
    with pytest.raises(TypeError, match="unknown parameter options"):
        parameter_descriptor("bad", (1.0, "x", {"rnage": (0.0, 2.0)}))


def test_start_up_values_within_range_are_taken_and_outside_refused(make_node):
    _, values = make_node([("limit", "0.2"), ("depth", "100")])
    assert values == {"gain": 2.0, "limit": 0.2, "depth": 100, "name": "x"}
    with pytest.raises(ParameterError, match=r"limit.*out of range.*range \[0.01, 0.5\]"):
        make_node([("limit", "0.6")])
    with pytest.raises(ParameterError, match="depth"):
        make_node([("depth", "0")])


def test_runtime_sets_are_applied_or_refused(make_node):
    from rclpy.parameter import Parameter
    applied = []

    def apply(changes):
        if changes.get("gain") == 9.0:
            raise ValueError("gain 9 makes the loop unstable")
        applied.append(changes)

    node, values = make_node(apply=apply)
    (r,) = node.set_parameters([Parameter("limit", value=0.1)])
    assert r.successful and values["limit"] == 0.1 and applied == [{"limit": 0.1}]
    (r,) = node.set_parameters([Parameter("limit", value=0.9)])
    assert not r.successful and "out of range" in r.reason and values["limit"] == 0.1
    (r,) = node.set_parameters([Parameter("depth", value=7)])
    assert not r.successful and "read-only" in r.reason and values["depth"] == 5
    (r,) = node.set_parameters([Parameter("gain", value=9.0)])      # the node's own check refuses
    assert not r.successful and r.reason == "gain 9 makes the loop unstable"
    assert values["gain"] == 2.0 and node.get_parameter("gain").value == 2.0
    assert applied == [{"limit": 0.1}]
