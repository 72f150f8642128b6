"""iRobot Create 3 (and TurtleBot 4) base: the robot speaks ROS 2 itself, so there is no
byte protocol here. :mod:`.base` holds the bridge's safety logic (clamping, deadman,
hazard latch, odometry-stall detection, stop confirmation) with the robot's topics
injected as plain values; :mod:`.fake` is a kinematic model of the robot behind its ROS
interface (fake-hardware mode). Neither imports ROS."""
from .base import (CREATE3_MAX_ANGULAR_RADPS, CREATE3_MAX_WHEEL_SPEED_MPS, CREATE3_WHEEL_BASE_M,
                   HAZARD_BACKUP_LIMIT, HAZARD_BUMP, HAZARD_CLIFF, HAZARD_NAMES, HAZARD_OBJECT_PROXIMITY,
                   HAZARD_STALL, HAZARD_WHEEL_DROP, Create3Base, Create3Status, Hazard)
from .fake import FakeCreate3

__all__ = ["CREATE3_MAX_ANGULAR_RADPS", "CREATE3_MAX_WHEEL_SPEED_MPS", "CREATE3_WHEEL_BASE_M",
           "HAZARD_BACKUP_LIMIT", "HAZARD_BUMP", "HAZARD_CLIFF", "HAZARD_NAMES", "HAZARD_OBJECT_PROXIMITY",
           "HAZARD_STALL", "HAZARD_WHEEL_DROP", "Create3Base", "Create3Status", "FakeCreate3", "Hazard"]
