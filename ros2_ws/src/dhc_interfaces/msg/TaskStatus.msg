# Navigator progress on the current task (paper Fig. 3 "alpha" events), on "task_status".
std_msgs/Header header
string robot_id
uint32 task_sequence
# Mode of the task being executed (NavigationTask.MODE_*).
uint8 mode
int32 cluster_id
int32 entry_index
# Arc length travelled along xi_{p,j} (busy) or distance still to go (transit), m.
float64 progress_m
# Length L_{p,j} of the trajectory (busy) or of the straight segment (transit), m.
float64 length_m
uint32 waypoint_index
uint32 n_waypoints
# Landmark being observed at the current waypoint, -1 if none.
int32 observing_landmark
# True once the task is complete (cluster sensed / target reached).
bool finished
# Robot position in the map frame, m (from motion capture).
geometry_msgs/Point position
# Total distance driven so far, m.
float64 distance_m
# True once the robot's sensing pipeline is up: motion-capture pose, pan angle, the
# stereo capture service and the landmark filter have all been heard. The auction
# coordinator does not start the auction before its navigator reports ready.
bool ready
