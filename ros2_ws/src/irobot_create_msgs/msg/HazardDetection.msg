# One hazard the Create 3 detects. header.frame_id names the sensor (e.g. bump_front_left,
# cliff_front_right, wheel_drop_left); header.stamp is when it was detected.

# Backing up is blocked: the robot only reverses over ground it has driven forward on
# (motion_control's safety_override parameter "backup_only" or "full" lifts this).
uint8 BACKUP_LIMIT=0
# The bumper is pressed.
uint8 BUMP=1
# A cliff sensor sees no floor.
uint8 CLIFF=2
# The wheels are stalled against something.
uint8 STALL=3
# A wheel has dropped fully.
uint8 WHEEL_DROP=4
# An obstacle is very close to the IR proximity sensors.
uint8 OBJECT_PROXIMITY=5

std_msgs/Header header
uint8 type
