# One piece of a piecewise polynomial p(t) = sum_k c_k (t - t_start)^k, t in [t_start, t_start + duration].
float64 t_start
float64 duration
# Number of output dimensions (3 for a point trajectory).
uint32 dimension
# Coefficients, row-major: dimension rows of (degree + 1) coefficients, lowest order first.
float64[] coefficients
