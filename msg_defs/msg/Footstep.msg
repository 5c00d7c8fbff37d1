# One swing of one leg: lift off at t_liftoff from `start`, touch down at t_touchdown on `target`.
string leg
float64 t_liftoff
float64 t_touchdown
geometry_msgs/Point start
geometry_msgs/Point target
# Swing-foot trajectory in the world frame over [t_liftoff, t_touchdown].
PolynomialSegment[] swing
