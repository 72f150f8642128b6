# Every hazard detected at this instant; empty when there is none.

std_msgs/Header header
irobot_create_msgs/HazardDetection[] detections
