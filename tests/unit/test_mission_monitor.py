"""MissionMonitor: completion from the robots' cumulative auction state, never from one status."""
from dhc_bringup.mission_monitor import MissionMonitor
from dhc_interfaces.msg import AuctionState, NavigationTask, TaskStatus


class FakeNode:
    def __init__(self):
        self.callbacks = {}

    def create_subscription(self, msg_type, topic, callback, qos):
        self.callbacks[topic] = callback


def state(robot, mode, sensed=(), completed=()):
    s = AuctionState()
    s.robot_id, s.mode = robot, mode
    s.sensed, s.completed = list(sensed), list(completed)
    return s


def status(mode, finished, x=0.0, distance=0.0):
    m = TaskStatus()
    m.mode, m.finished, m.distance_m = mode, finished, distance
    m.position.x = x
    return m


def test_clusters_sensed_and_who_from_cumulative_state_even_if_most_messages_are_missed():
    node = FakeNode()
    mon = MissionMonitor(node, ["r1", "r2", "r3"], [0, 1, 2, 3])
    # r1 completed 0 then 2; only its latest state is heard (the earlier ones were missed)
    node.callbacks["/r1/auction/state"](state("r1", "busy", sensed=[0, 2], completed=[0, 2]))
    node.callbacks["/r3/auction/state"](state("r3", "transit", sensed=[0, 1], completed=[1]))
    assert not mon.all_sensed()
    node.callbacks["/r2/auction/state"](state("r2", "depot", sensed=[0, 1, 2, 3], completed=[3]))
    assert mon.all_sensed()
    assert mon.sensed_by() == {0: ["r1"], 1: ["r3"], 2: ["r1"], 3: ["r2"]}
    # a later, older-looking message never shrinks the record
    node.callbacks["/r1/auction/state"](state("r1", "busy", sensed=[0], completed=[0]))
    assert mon.sensed_by()[2] == ["r1"] and mon.all_sensed()


def test_done_needs_the_auction_done_with_everything_sensed_and_the_navigator_stopped():
    node = FakeNode()
    mon = MissionMonitor(node, ["r1", "r2"], [0, 1])
    node.callbacks["/r1/auction/state"](state("r1", "done", sensed=[0], completed=[0]))
    node.callbacks["/r1/task_status"](status(NavigationTask.MODE_DONE, True))
    assert mon.done_robots() == set()                  # r1 does not know cluster 1 is sensed yet
    node.callbacks["/r1/auction/state"](state("r1", "done", sensed=[0, 1], completed=[0]))
    assert mon.done_robots() == {"r1"}
    node.callbacks["/r2/auction/state"](state("r2", "done", sensed=[0, 1], completed=[1]))
    node.callbacks["/r2/task_status"](status(NavigationTask.MODE_DEPOT, False))
    assert mon.done_robots() == {"r1"}                 # r2's navigator still drives to its depot
    node.callbacks["/r2/task_status"](status(NavigationTask.MODE_DONE, True, distance=3.5))
    assert mon.done_robots() == {"r1", "r2"}
    assert mon.distance_per_robot() == {"r1": 0.0, "r2": 3.5}


def test_unknown_cluster_ids_in_messages_are_ignored():
    node = FakeNode()
    mon = MissionMonitor(node, ["r1"], [0])
    node.callbacks["/r1/auction/state"](state("r1", "busy", sensed=[7], completed=[7]))
    assert not mon.all_sensed() and mon.sensed_by() == {0: []}
