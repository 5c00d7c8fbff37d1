# A complete statically stable crawl: footholds, swing schedule and the COG spline.
std_msgs/Header header
# header.stamp: the sim time at which plan time 0 falls.
# Increments each time the planner makes a new plan.
uint32 plan_id
string planner
string[] foot_names
# Foothold of each foot at t = 0, in foot_names order.
geometry_msgs/Point[] initial_footholds
Footstep[] steps
# Centre-of-gravity trajectory (world frame, quintic pieces).
PolynomialSegment[] cog
# Critical points of the line-based planner (paper Fig. 3).
geometry_msgs/Point[] dco
geometry_msgs/Point[] si
geometry_msgs/Point[] so
float64 duration
# Walking heading (yaw, rad) and the nominal COM offset in the body frame (body = COG - R(yaw) offset).
float64 heading
geometry_msgs/Vector3 com_offset_body
# Body attitude (pitch, roll in rad; 2-D quintic pieces) following the terrain; empty = level.
PolynomialSegment[] attitude
# Planner parameters as JSON text, for the record.
string params_json
