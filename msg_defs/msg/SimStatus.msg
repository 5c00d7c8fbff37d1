# Simulator bookkeeping, published every tick.
std_msgs/Header header
uint64 tick
uint64 missed_commands
uint64 rejected_commands
string last_rejection
bool fallen
# Ground-truth base pose in the world frame (same as mocap without noise).
geometry_msgs/Pose base_pose_truth
