# Ground truth for analysis, no sensor: the robot's contacts with unperceived obstacles in the last
# physics step of a control tick. The sim publishes it only on ticks with such a contact.
std_msgs/Header header
uint64 tick
# Robot link touching an obstacle (e.g. lf_foot, lf_lower_leg, body), one entry per contact point.
string[] links
# z of the obstacle's surface normal at that contact: 1 on its top face, 0 on a side, between on an edge.
float64[] normal_z
