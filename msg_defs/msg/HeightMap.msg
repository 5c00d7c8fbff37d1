# A terrain height map on a regular grid (the planner's view: no unperceived obstacles).
# heights[i * ny + j] is the height (m, world z) at x = x0 + i * resolution, y = y0 + j * resolution.
# NaN marks unknown cells.
std_msgs/Header header
float64 x0
float64 y0
float64 resolution
uint32 nx
uint32 ny
float32[] heights
