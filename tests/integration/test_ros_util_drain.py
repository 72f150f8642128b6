"""dhc_ros_util.drain.take_pending over real DDS: the backlog of a subscription, oldest
first, at most ``limit`` per call; raw bytes or messages; nothing once destroyed."""
import pytest

from rosutil import spin_until


@pytest.mark.parametrize("raw", [True, False])
def test_take_pending_takes_the_backlog_in_order_and_at_most_limit(ros, raw):
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import UInt32

    from dhc_ros_util.drain import take_pending
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
    taker = rclpy.create_node("drain_taker")           # never spun: only take_pending takes from it
    try:
        sub = taker.create_subscription(UInt32, "/drain_test", lambda m: None, qos, raw=raw)
        seen = []                                     # a spun reader of the same participant
        ros.create_subscription(UInt32, "/drain_test", seen.append, qos)
        pub = ros.create_publisher(UInt32, "/drain_test", qos)
        assert spin_until(ros, lambda: pub.get_subscription_count() >= 2, 20)
        for k in range(50):
            pub.publish(UInt32(data=k))
        assert spin_until(ros, lambda: len(seen) == 50, 20)
        got, sizes = [], []

        def take():
            batch = take_pending(sub, 8)
            sizes.append(len(batch))
            got.extend(batch)
            return len(got) >= 50
        assert spin_until(ros, take, 20), sizes
        assert sizes[0] == 8 and max(sizes) <= 8, sizes   # the backlog was waiting: a full batch at once
        values = [deserialize_message(m, UInt32).data if raw else m.data for m, _ in got]
        assert values == list(range(50))
        assert all(isinstance(m, bytes) == raw for m, _ in got)
        assert all(info["received_timestamp"] >= info["source_timestamp"] > 0 for _, info in got)
        assert take_pending(sub, 8) == []                  # nothing left
        taker.destroy_subscription(sub)
        pub.publish(UInt32(data=99))
        assert take_pending(sub, 8) == []                  # destroyed: empty, no error
    finally:
        taker.destroy_node()
