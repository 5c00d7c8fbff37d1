# Forces of the ground on all four feet at one instant, world frame, newtons.
# Feet in the contract order (lf, lh, rf, rh); foot_names says so on the wire.
std_msgs/Header header
string[] foot_names
geometry_msgs/Vector3[] forces
bool[] contact
