# Everything the simulator measured in one control tick, so that a controller never mixes
# readings from different ticks. Flat arrays (no nested messages): cheap to (de)serialize
# at the host rate in Python (100 Hz; 500 Hz with servo: host); the layouts are fixed here and
# in msg_defs/convert.py.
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
# Feet in the contract order; foot_forces (4 x 3, row-major, N): force of the ground on each
# foot in the world frame; contact (4): normal force above the simulator's threshold.
string[] foot_names
float64[] foot_forces
bool[] contact
# IMU in the body frame: orientation quaternion x y z w (4), angular velocity (3, rad/s),
# specific force (3, m/s^2; +9.81 up at rest).
float64[] imu_orientation
float64[] imu_angular_velocity
float64[] imu_linear_acceleration
# Motion-capture base pose in the world frame: position (3, m), quaternion x y z w (4).
float64[] mocap_pose
