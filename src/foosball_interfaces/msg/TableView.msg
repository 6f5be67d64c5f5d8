# The game as a viewer shows it: sim_node's newest step, published at most `view_rate` times
# per second of wall time and only while someone subscribes (viewer_node), so that watching a
# lockstep game adds no reader to the thousands of messages a second its agents exchange.

# The newest step's ball, game state and joints, as /table/state carries them (the ball is
# the simulator's: the truth when the camera runs).
TableState state
# Seconds each team's policy took to decide the targets that drove this step, as their
# RodTargets.decision_time said (0 before a team answered).
float64 home_decision_time
float64 away_decision_time
