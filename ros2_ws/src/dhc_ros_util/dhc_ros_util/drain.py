"""Take every message already waiting in a subscription, not one per executor cycle.

rclpy's executors take *one* message per ready subscription per wait-set cycle, and a
cycle rebuilds the whole wait set in Python. A node with many subscriptions on a loaded
machine (the bag recorder: 85 topics of a 4-robot team at load 60 on 2 cores) then runs
about 2.5 cycles per second, so every topic faster than that is cut to 2.5 Hz: the DDS
history (KEEP_LAST) overwrites the rest before they are taken. Draining the subscription
from its own callback takes the backlog at the cost of a ``take`` each.
"""
from rclpy.exceptions import InvalidHandle


def take_pending(subscription, limit):
    """Messages waiting in ``subscription``'s history, taken now, oldest first.

    Parameters
    ----------
    subscription : rclpy.subscription.Subscription
    limit : int
        Take at most this many (bounds the time one callback spends, so a flooded topic
        cannot starve the others).

    Returns
    -------
    list of tuple
        ``(message, message_info)`` as rclpy's executor takes them: ``message`` is
        ``bytes`` for a ``raw`` subscription, ``message_info`` a dict with
        ``source_timestamp`` and ``received_timestamp`` (ns). Empty once the subscription
        is destroyed.
    """
    out = []
    for _ in range(int(limit)):
        try:
            with subscription.handle:
                got = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        except InvalidHandle:
            break
        if got is None:
            break
        out.append(got)
    return out
