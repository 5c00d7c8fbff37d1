# The joint command answering one robot-state tick, for the robot's servo. Every servo period the
# servo applies, at the joint state and foot forces it measures then (paper eqs. 6 and 9):
#   tau = effort - kp (q - position) - kd (qdot - velocity) + kf J_f^T (F_m - contact_forces_predicted)
# with the references held between commands as ldog_sim/servo.py says (by default the angle
# reference is held and velocity taken as 0, as the paper's host sends joint angle references).
# A command with kp = kd = kf = 0 is a pure torque command: effort is the whole joint torque.
# A pure torque command may leave every servo array (position .. kf, foot_names) empty: empty
# reads as zeros. Otherwise every servo array is full size. Units SI.
# header.stamp: the time t of the robot state this command answers.
std_msgs/Header header
# Control tick index of the RobotState this command answers.
uint64 tick
# Joint names in the contract order; effort, position, velocity, kp, kd follow it (a permuted
# order is accepted and put back by name).
string[] joint_names
# Feed-forward torque u_ff per joint (N m).
float64[] effort
# Joint angle references q_ref at header.stamp (rad) and joint rate references v_ref (rad/s).
float64[] position
float64[] velocity
# PD gains per joint: kp (N m/rad), kd (N m s/rad); >= 0.
float64[] kp
float64[] kd
# Feet in the contract order; contact_forces_predicted and kf follow it.
string[] foot_names
# Predicted force of the ground on each foot F^ of eq. (7) (4 x 3, row-major, N, world frame,
# like RobotState.foot_forces); zero rows for swing feet.
float64[] contact_forces_predicted
# Force-feedback gain K_F per foot (dimensionless, >= 0).
float64[] kf
