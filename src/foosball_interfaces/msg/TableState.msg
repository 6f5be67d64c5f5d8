# One lockstep step's whole state in one message: what /ball, /rods/state and /game/state carry
# for the step, published by sim_node on /table/state just before them. Agents in lockstep
# read this one topic (one message per step instead of three); every other reader keeps the
# three standard topics, which carry the same values.

# The step's ball (its header: the step's simulation time, frame "table").
BallState ball
# The step's game state (same stamp).
GameState game
# The joints in foosball_core.messages.joint_names order (home's slides, then its spins, then
# away's), the values /rods/state has: metres and radians, and their rates.
float64[] position
float64[] velocity
