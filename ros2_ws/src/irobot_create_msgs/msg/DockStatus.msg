# The dock as the robot sees it.

std_msgs/Header header  # when the dock state was read
bool dock_visible       # the docking sensors see the dock
bool is_docked          # the robot sits on the dock
