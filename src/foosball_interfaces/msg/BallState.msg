# Ball position and velocity in the `table` frame (origin at the home goal-end corner,
# x towards the away goal, y across the table). SI units.

# Stamp: the time the ball was at this state (simulation step time or camera capture time);
# frame_id is "table".
std_msgs/Header header

# Position of the ball centre along the table, metres, 0 (home goal line) to 1.2 (away).
float64 x
# Position of the ball centre across the table, metres, 0 to 0.68.
float64 y
# Velocity along x, metres per second.
float64 vx
# Velocity along y, metres per second.
float64 vy

# True when the ball was seen in this frame (always true for simulator truth); false while it
# is hidden, when x, y, vx, vy are the tracker's prediction.
bool visible
# One-sigma uncertainty of the position, metres; 0 for simulator truth, growing while hidden.
float64 position_stddev
