# A ball seen in an image pair but not measured: cut by the image border, partly occluded,
# or in one camera only. Published by triangulation_kf on "landmarks/sightings" so that the
# navigator can re-aim the rig at it; never fused into an estimate.

# stamp = capture time of the image pair; frame_id = the world (map) frame of point.
std_msgs/Header header
string robot_id
int32 landmark_id
# Colour name of the ball (e.g. "cyan").
string color
# Why it was not measured: the rejection reason (border, occluded, missing, ...).
string reason
# Approximate world position, m: the blob's bearing (its column in the image it was seen
# in) at the depth of the landmark's current estimate.
geometry_msgs/Point point
