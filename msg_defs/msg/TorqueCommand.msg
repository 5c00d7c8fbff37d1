# Joint torques answering one robot-state tick (N m), contract joint order.
std_msgs/Header header
uint64 tick
string[] joint_names
float64[] effort
