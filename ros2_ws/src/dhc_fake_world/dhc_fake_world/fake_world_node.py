"""``fake_world``: the physical world of fake-hardware mode.

* one simulated iRobot Create 2/1 per serial-base robot speaking the Open Interface on
  its own pty (``<device_dir>/<robot>_create``), or, for a ``base: create3`` robot (its
  entry of ``create3_namespaces`` not empty), a fake Create 3 behind the robot's own ROS
  topics under that namespace (:mod:`dhc_fake_world.fake_create3_node`); and one
  simulated Dynamixel pan servo
  (``<device_dir>/<robot>_servo``): the REAL ``create_driver`` / ``servo_driver`` nodes
  open these paths, so the real driver code runs against protocol-accurate simulators;
* ground-truth landmarks sampled once from the bundle's priors (seeded), written to
  ``truth_path`` and published latched on ``/fake_world/landmarks``;
* a motion-capture pose per robot on ``/<robot>/mocap/pose`` (geometry_msgs/PoseStamped,
  map frame, like the lab's OptiTrack, §VII), with configurable noise;
* what the fake cameras need to render: ``/<robot>/fake/base_truth`` (PoseStamped) and
  ``/<robot>/fake/pan_truth`` (sensor_msgs/JointState, joint ``pan_joint``, rad), both
  with the stamp of the mocap pose of the same instant (the cameras render the world as
  it was at their image stamp);
* fault injection for tests: ``/fake_world/fault`` (std_msgs/String
  ``"<robot> <fault> <value>"`` with fault in wheel_drop, cliff, bump, garbage, stall,
  unplug, replug, cut (value ``OPCODE/BYTES``: the link dies after that many bytes of the
  next such command and comes back 0.5 s later) for the Create; on a Create 3 robot
  wheel_drop, cliff, bump, kidnap and stall / odom_stall (its odom goes silent); and servo_brown_out
  (value: boot time s), servo_unplug, servo_replug, servo_late (value: probability; the
  late replies come 0.1 s late) for the pan servo).
"""
import json
import math
import os
import pathlib

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from dhc_interfaces.msg import LandmarkEstimate, LandmarkEstimateArray
from dhc_ros_util import LATCHED, RELIABLE, SENSOR_STREAM, declare_parameters, run_node

PARAMETERS = {
    "bundle_path": ("", "policy bundle whose landmark priors the truth is drawn from"),
    "robot_names": (["r1"], "robots to simulate"),
    "start_poses": ([0.0, 0.0, 0.0], "flat [x m, y m, yaw rad] per robot, map frame"),
    "device_dir": ("/tmp/dhc-dev", "directory of the simulated devices' pty links"),
    "truth_path": ("", "where to write the ground truth JSON (default: <device_dir>/../world_truth.json)"),
    "truth_mode": ("sample_prior", "'sample_prior' (truth = prior mean + scale * N(0, prior cov)) or 'prior_mean'"),
    "truth_sigma_scale": (0.5, "scale of the prior standard deviation when sampling the truth (< 1: the prior is conservative)",
                          {"range": (0.0, 10.0)}),
    "seed": (1, "seed of the ground truth and of the simulators' faults", {"range": (0, 2147483647)}),
    "mocap_rate_hz": (50.0, "motion-capture pose rate [Hz]", {"range": (1.0, 1000.0)}),
    "mocap_noise_m": (0.001, "motion-capture position noise, standard deviation [m]",
                      {"range": (0.0, 1.0), "dynamic": True}),
    "mocap_noise_rad": (0.002, "motion-capture yaw noise, standard deviation [rad]",
                        {"range": (0.0, 1.0), "dynamic": True}),
    "create_model": ("create2", "simulated robot model of the serial-base robots: create2 or create1"),
    "robot_models": ([""], "per robot (same order as robot_names): create2 or create1, overriding "
                           "create_model; '' or a shorter list = create_model"),
    "create3_namespaces": ([""], "per robot (same order as robot_names): the namespace of its fake Create 3's "
                                 "topics (e.g. /r2/create3), '' = a serial Create on a pty"),
    "servo_max_speed_rad_s": (4.8, "simulated servo speed limit [rad/s]", {"range": (0.01, 100.0)}),
    "map_frame": ("map", "frame id of all world poses"),
}


def yaw_quaternion(yaw):
    """(x, y, z, w) of a rotation by ``yaw`` rad about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class FakeWorld(Node):
    """Hosts the simulators and publishes ground truth (see module docstring)."""

    def __init__(self):
        super().__init__("fake_world")
        self.p = declare_parameters(self, PARAMETERS)
        from dhc_hardware.create.simulator import CreateSimulator
        from dhc_hardware.servo.simulator import ServoSimulator
        names = list(self.p["robot_names"])
        poses = np.asarray(self.p["start_poses"], dtype=float).reshape(-1, 3)
        if len(poses) != len(names):
            raise ValueError(f"start_poses has {len(poses)} poses for {len(names)} robots")
        dev = pathlib.Path(self.p["device_dir"])
        dev.mkdir(parents=True, exist_ok=True)
        self.rng = np.random.default_rng(int(self.p["seed"]))
        self.creates, self.servos, self.create3s, self._create3_ifaces = {}, {}, {}, []
        c3ns = _per_robot(self.p["create3_namespaces"], len(names), "create3_namespaces")
        models = _per_robot(self.p["robot_models"], len(names), "robot_models")
        for k, (name, pose) in enumerate(zip(names, poses)):
            if c3ns[k]:
                from dhc_hardware.create3.fake import FakeCreate3

                from .fake_create3_node import FakeCreate3Interface
                self.create3s[name] = self.creates[name] = FakeCreate3(tuple(pose))
                self._create3_ifaces.append(FakeCreate3Interface(self, self.creates[name], c3ns[k]))
            else:
                self.creates[name] = CreateSimulator(model=models[k] or self.p["create_model"],
                                                     link_path=str(dev / f"{name}_create"),
                                                     seed=int(self.p["seed"]) + k, pose=tuple(pose))
            self.servos[name] = ServoSimulator(link_path=str(dev / f"{name}_servo"),
                                               max_speed_rad_s=float(self.p["servo_max_speed_rad_s"]),
                                               seed=int(self.p["seed"]) + 100 + k)
            if name not in self.create3s:
                self.creates[name].start()
            self.servos[name].start()
        self.get_logger().info(f"simulating {len(names)} robots; devices in {dev}")
        self.truth = self._make_truth()
        self.truth_pub = self.create_publisher(LandmarkEstimateArray, "/fake_world/landmarks", LATCHED)
        self.truth_pub.publish(self._truth_msg())
        self.pubs = {}
        for name in names:
            self.pubs[name] = (
                self.create_publisher(PoseStamped, f"/{name}/mocap/pose", SENSOR_STREAM),
                self.create_publisher(PoseStamped, f"/{name}/fake/base_truth", RELIABLE),
                self.create_publisher(JointState, f"/{name}/fake/pan_truth", RELIABLE),
            )
        self.create_subscription(String, "/fake_world/fault", self._on_fault, RELIABLE)
        self.create_timer(1.0 / float(self.p["mocap_rate_hz"]), self._publish)

    def _make_truth(self):
        from planner_core.bundle import load_bundle
        lm = load_bundle(self.p["bundle_path"]).landmarks
        truth = []
        for i, lid in enumerate(lm.ids):
            mean = np.asarray(lm.means[i], dtype=float)
            cov = np.asarray(lm.covariances[i], dtype=float)
            if self.p["truth_mode"] == "prior_mean":
                pos = mean
            else:
                pos = mean + float(self.p["truth_sigma_scale"]) * self.rng.multivariate_normal(np.zeros(3), cov)
            truth.append({"id": int(lid), "color": str(lm.colors[i]), "position": [float(v) for v in pos],
                          "prior_mean": mean.tolist()})
        path = self.p["truth_path"] or str(pathlib.Path(self.p["device_dir"]).parent / "world_truth.json")
        tmp = f"{path}.tmp"
        with open(tmp, "w") as fh:
            json.dump({"landmarks": truth, "seed": int(self.p["seed"]), "mode": self.p["truth_mode"]}, fh, indent=2)
        os.replace(tmp, path)
        self.get_logger().info(f"ground truth of {len(truth)} landmarks written to {path}")
        return truth

    def _truth_msg(self):
        msg = LandmarkEstimateArray()
        msg.header.frame_id = self.p["map_frame"]
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.robot_id = "fake_world"
        for t in self.truth:
            e = LandmarkEstimate()
            e.landmark_id = t["id"]
            e.color = t["color"]
            e.position.x, e.position.y, e.position.z = t["position"]
            e.covariance = [0.0] * 9
            msg.estimates.append(e)
        return msg

    def _pose_msg(self, stamp, x, y, yaw):
        m = PoseStamped()
        m.header.stamp = stamp
        m.header.frame_id = self.p["map_frame"]
        m.pose.position.x, m.pose.position.y = float(x), float(y)
        (m.pose.orientation.x, m.pose.orientation.y,
         m.pose.orientation.z, m.pose.orientation.w) = yaw_quaternion(yaw)
        return m

    def _publish(self):
        stamp = self.get_clock().now().to_msg()
        sp, sr = float(self.p["mocap_noise_m"]), float(self.p["mocap_noise_rad"])
        for name, (mocap, base, pan) in self.pubs.items():
            x, y, yaw = self.creates[name].pose()
            base.publish(self._pose_msg(stamp, x, y, yaw))
            nx, ny = self.rng.normal(0.0, sp, 2) if sp > 0 else (0.0, 0.0)
            nyaw = self.rng.normal(0.0, sr) if sr > 0 else 0.0
            mocap.publish(self._pose_msg(stamp, x + nx, y + ny, yaw + nyaw))
            js = JointState()
            js.header.stamp = stamp
            js.name = ["pan_joint"]
            js.position = [float(self.servos[name].angle())]
            pan.publish(js)

    def _on_fault(self, msg):
        parts = msg.data.split()
        if len(parts) != 3 or parts[0] not in self.creates:
            self.get_logger().warning(f"fault {msg.data!r} ignored: expected '<robot> <fault> <value>'")
            return
        robot, fault, value = parts
        sim, servo = self.creates[robot], self.servos[robot]
        if robot in self.create3s and not fault.startswith("servo_"):
            from .fake_create3_node import FAULTS, apply_fault
            if not apply_fault(sim, fault, value):
                self.get_logger().warning(f"fault {fault!r} does not apply to the Create 3 of {robot}; one of {FAULTS}")
                return
            self.get_logger().warning(f"injected fault: {robot} {fault} {value}")
            return
        on = value.lower() in ("1", "true", "on")

        def cut():
            opcode, keep = (int(v) for v in value.split("/"))
            sim.cut_link(keep, opcode=opcode, replug_after_s=0.5)

        actions = {
            "wheel_drop": lambda: sim.set_wheel_drop(on),
            "cliff": lambda: sim.set_cliff(on),
            "bump": lambda: sim.set_bump(on, on),
            "garbage": lambda: sim.inject_garbage(int(value)),
            "stall": lambda: sim.stall_stream(on),
            "unplug": sim.unplug,
            "replug": sim.replug,
            "cut": cut,
            "servo_brown_out": lambda: servo.brown_out(float(value)),
            "servo_unplug": servo.unplug,
            "servo_replug": servo.replug,
            "servo_late": lambda: servo.set_late_replies(float(value), 0.1),
        }
        if fault not in actions:
            self.get_logger().warning(f"unknown fault {fault!r}; one of {sorted(actions)}")
            return
        try:
            actions[fault]()
        except (ValueError, TypeError) as exc:  # a malformed value: logged, the world goes on
            self.get_logger().warning(f"fault {msg.data!r} ignored: {exc}")
            return
        self.get_logger().warning(f"injected fault: {robot} {fault} {value}")

    def on_process_exit(self):
        sims = [s for n, s in self.creates.items() if n not in self.create3s] + list(self.servos.values())
        for sim in sims:
            try:
                sim.stop()
            except Exception as exc:  # keep stopping the others
                self.get_logger().error(f"simulator stop failed: {exc}")


def _per_robot(values, n, name):
    values = [str(v) for v in values]
    if len(values) > n:
        raise ValueError(f"{name} has {len(values)} entries for {n} robots")
    return values + [""] * (n - len(values))


def main(args=None):
    return run_node(FakeWorld, args)
