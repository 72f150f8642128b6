"""``lifecycle_manager``: configures and activates a robot's lifecycle nodes, in order.

Like Nav2's lifecycle manager: the managed nodes (``node_names``, relative to the
manager's namespace, e.g. ``create_driver`` and ``servo_driver`` of ``/r1``) are brought
to ``active`` one after the other through their ``<node>/change_state`` services, their
``<node>/get_state`` is polled every ``check_period_s``, a failed transition (e.g. the
serial port is not there yet) is retried after ``retry_period_s``, and with
``keep_active`` a node that leaves ``active`` is brought back. Services
``lifecycle_manager/startup`` and ``lifecycle_manager/shutdown`` (std_srvs/Trigger)
set the goal to all-active / all-inactive (reverse order) and answer at once; the
progress is in the log and on ``diagnostics`` (one status per managed node).

The drivers it manages run with ``autostart: false``. The planning of the transitions
is :class:`dhc_lifecycle_manager.sequencer.LifecycleSequencer` (no ROS).
"""
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node
from std_srvs.srv import Trigger

from dhc_lifecycle_manager.sequencer import LifecycleSequencer
from dhc_ros_util import RELIABLE, declare_parameters, diagnostics_status, run_node
from dhc_ros_util import DIAGNOSTICS_TOPIC, diagnostics_name

PARAMETERS = {
    "node_names": (["create_driver", "servo_driver"], "managed lifecycle nodes (relative names), in bring-up order"),
    "autostart": (True, "bring the managed nodes up at start (else wait for lifecycle_manager/startup)"),
    "check_period_s": (0.5, "state polling and transition period [s]", {"range": (0.01, 60.0)}),
    "transition_timeout_s": (10.0, "a state query or transition unanswered this long counts as failed [s]",
                             {"range": (0.1, 600.0), "dynamic": True}),
    "retry_period_s": (2.0, "wait before retrying a failed transition of a node [s]", {"range": (0.01, 600.0)}),
    "wait_for_node_s": (10.0, "a node that does not answer holds back the later ones this long [s]",
                        {"range": (0.0, 3600.0)}),
    "keep_active": (True, "bring back a managed node that leaves 'active' after startup", {"dynamic": True}),
}

TRANSITION_IDS = {"configure": Transition.TRANSITION_CONFIGURE,
                  "activate": Transition.TRANSITION_ACTIVATE,
                  "deactivate": Transition.TRANSITION_DEACTIVATE}


class LifecycleManager(Node):
    """Maps :class:`LifecycleSequencer` onto lifecycle_msgs services."""

    def __init__(self):
        super().__init__("lifecycle_manager")
        self.p = declare_parameters(self, PARAMETERS)
        self.sequencer = LifecycleSequencer(self.p["node_names"], self.p["retry_period_s"],
                                            self.p["wait_for_node_s"], now=time.monotonic())
        self.acting = bool(self.p["autostart"])      # driving toward the goal (else monitoring only)
        self.states = {}                             # node -> last state label (None: no answer)
        self.queries = {}                            # node -> (future, sent at)
        self.change = None                           # (Request, future, sent at)
        self.get_clients = {n: self.create_client(GetState, f"{n}/get_state") for n in self.sequencer.node_names}
        self.set_clients = {n: self.create_client(ChangeState, f"{n}/change_state")
                            for n in self.sequencer.node_names}
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        self.create_service(Trigger, "lifecycle_manager/startup", lambda rq, rs: self._set_goal("active", rs))
        self.create_service(Trigger, "lifecycle_manager/shutdown", lambda rq, rs: self._set_goal("inactive", rs))
        self.create_timer(self.p["check_period_s"], self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._reported = {}
        self.get_logger().info(f"managing {self.sequencer.node_names} "
                               f"({'autostart' if self.acting else 'waiting for startup'})")

    # services -------------------------------------------------------------------------
    def _set_goal(self, goal, response):
        self.sequencer.set_goal(goal, time.monotonic())
        self.acting = True
        response.success = True
        response.message = f"{goal}: {', '.join(self.sequencer.order())}"
        self.get_logger().info(f"goal {goal} requested")
        return response

    # polling and transitions ----------------------------------------------------------
    def _tick(self):
        now = time.monotonic()
        self._poll_states(now)
        if self.change is not None:
            self._finish_change(now)
            return
        if not self.acting:
            return
        if self.sequencer.reached(self.states):
            if not self.p["keep_active"] or self.sequencer.goal != "active":
                self.acting = False
            return
        request = self.sequencer.next_request(self.states, now)
        if request is None:
            return
        client = self.set_clients[request.node]
        if not client.service_is_ready():
            self.sequencer.transition_failed(request.node, now)
            return
        msg = ChangeState.Request()
        msg.transition.id = TRANSITION_IDS[request.transition]
        self.get_logger().info(f"{request.node}: {request.transition}")
        self.change = (request, client.call_async(msg), now)

    def _finish_change(self, now):
        request, future, sent = self.change
        if future.done():
            result = future.result()
            ok = result is not None and result.success
            if not ok:
                self.sequencer.transition_failed(request.node, now)
                self.get_logger().warning(f"{request.node}: {request.transition} failed; retrying in "
                                          f"{self.sequencer.retry_period_s:g} s")
            self.change = None
            self.states.pop(request.node, None)         # re-query before planning again
        elif now - sent > self.p["transition_timeout_s"]:
            self.sequencer.transition_failed(request.node, now)
            self.get_logger().error(f"{request.node}: {request.transition} unanswered after "
                                    f"{self.p['transition_timeout_s']:g} s")
            self.change = None

    def _poll_states(self, now):
        for node, client in self.get_clients.items():
            pending = self.queries.get(node)
            if pending is not None:
                future, sent = pending
                if future.done():
                    result = future.result()
                    self._set_state(node, None if result is None else result.current_state.label)
                    del self.queries[node]
                elif now - sent > self.p["transition_timeout_s"]:
                    self._set_state(node, None)
                    del self.queries[node]
                continue
            if client.service_is_ready():
                self.queries[node] = (client.call_async(GetState.Request()), now)
            else:
                self._set_state(node, None)

    def _set_state(self, node, label):
        if self._reported.get(node, "?") != label:      # log every change once
            self._reported[node] = label
            if label is None:
                self.get_logger().warning(f"{node}: not answering")
            else:
                self.get_logger().info(f"{node}: {label}")
        self.states[node] = label

    def _publish_diagnostics(self):
        problems = self.sequencer.problems(self.states)
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for node in self.sequencer.node_names:
            state = self.states.get(node)
            if state == self.sequencer.goal:
                level, msg = DiagnosticStatus.OK, state
            elif node in problems:
                level, msg = DiagnosticStatus.ERROR, problems[node]
            else:
                level, msg = DiagnosticStatus.WARN, f"{state} -> {self.sequencer.goal}"
            arr.status.append(diagnostics_status(diagnostics_name(self, node), node, level, msg,
                                                 {"goal": self.sequencer.goal, "state": state}))
        self.diag_pub.publish(arr)


def main(args=None):
    return run_node(LifecycleManager, args)


if __name__ == "__main__":
    raise SystemExit(main())
