# True while the robot has been lifted off the floor (or put down elsewhere).

std_msgs/Header header
bool is_kidnapped
