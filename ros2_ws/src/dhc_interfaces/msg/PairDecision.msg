# What triangulation_kf decided for one stereo pair it received. Published on
# "landmarks/pair_decisions" for every pair (both images), and for every image whose
# other half never came, so that a replay of the recording can honour the decisions that
# depended on when messages arrived (inputs_late, a pair the node never received), which
# no replay of the recorded inputs can remake.

string OUTCOME_PROCESSED=processed
string OUTCOME_INPUTS_LATE=inputs_late
string OUTCOME_NO_POSE=no_pose
string OUTCOME_RIG_MOVING=rig_moving
string OUTCOME_BAD_IMAGE=bad_image
string OUTCOME_UNPAIRED_IMAGE=unpaired_image

# stamp = the images' stamp (capture time); frame_id = the world (map) frame.
std_msgs/Header header
string robot_id
# 0, 1, 2, ... from the node's start, one per message: a gap in a recording means that
# records were lost (the replay then decides the pairs without a record itself).
uint32 sequence
# "processed" (the pair reached the detector), or why the whole pair was rejected
# (one of the OUTCOME_* constants).
string outcome
# Landmarks fused from this pair (outcome "processed"; empty when none was).
int32[] fused_landmark_ids
# Time from the pair's completion (its second image) to this decision, s.
float64 wait_s
