# Everything the simulator measured in one control tick, so that a controller
# never mixes readings from different ticks.
std_msgs/Header header
# Control tick index; the TorqueCommand answering this state carries the same tick.
uint64 tick
# Joint names in the contract (pinocchio) order; q, v, tau_measured follow it.
string[] joint_names
# Generalized configuration (19): base position (m), base quaternion x y z w, 12 joint angles (rad).
float64[] q
# Generalized velocity (18): base linear and angular velocity in the base frame, 12 joint rates.
float64[] v
# Joint torques actually applied in the last step (N m), after clamping.
float64[] tau_measured
FootForces foot_forces
sensor_msgs/Imu imu
# Motion-capture base pose in the world frame.
geometry_msgs/Pose base_pose
