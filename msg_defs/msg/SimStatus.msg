# Simulator bookkeeping, published every tick.
std_msgs/Header header
uint64 tick
uint64 missed_commands
uint64 rejected_commands
string last_rejection
bool fallen
# Ground-truth base pose in the world frame (same as mocap without noise).
geometry_msgs/Pose base_pose_truth
# What the servo did in the tick that led to this state, per joint in joint_names order (contract
# order), N m, means over the tick's physics steps: tau_applied the applied torque after clamping
# (RobotState.tau_measured); tau_servo_feedforward, tau_servo_pd, tau_servo_force the terms of
# the servo law (feed-forward, PD, force feedback) before clamping.
string[] joint_names
float64[] tau_applied
float64[] tau_servo_feedforward
float64[] tau_servo_pd
float64[] tau_servo_force
