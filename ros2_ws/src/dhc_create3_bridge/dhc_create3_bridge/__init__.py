"""iRobot Create 3 / TurtleBot 4 base in place of create_driver, over the robot's own ROS 2 topics."""
