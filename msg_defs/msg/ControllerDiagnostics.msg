# Why each torque was sent: the terms of eq. (6) and (9) for one tick.
std_msgs/Header header
uint64 tick
string variant
# ok | no_state | tilt | bad_state | bad_plan : the controller's safety state.
string safety_state
string safety_reason
string[] joint_names
float64[] tau_total
float64[] tau_feedforward
float64[] tau_feedback_p
float64[] tau_feedback_d
float64[] tau_force
float64[] q_desired
float64[] q_error
float64[] v_error
bool[] stance
# Ground-on-foot forces (4 x 3, row-major, N, world frame, contract foot order):
# predicted by eq. (7) (zero rows for swing feet) and measured by the foot sensors.
float64[] contact_forces_predicted
float64[] contact_forces_measured
# False when the assumptions of the QR inverse dynamics are violated (rank-deficient J_c).
bool id_assumptions_ok
float64 plan_time
