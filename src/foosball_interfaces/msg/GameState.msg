# Score, clock and phase of the game, published every simulation step.

uint8 PHASE_KICKOFF=0
uint8 PHASE_PLAYING=1
uint8 PHASE_GOAL=2
uint8 PHASE_STALL_RESET=3
uint8 PHASE_FINISHED=4

# Stamp: simulation time of this state; frame_id is "table".
std_msgs/Header header
# Simulation step index, 120 steps per second, counted from the start of the game.
uint64 step
# Game time elapsed, seconds.
float64 elapsed
# Goals scored by the home team (defends x = 0).
uint32 home_score
# Goals scored by the away team (defends x = 1.2).
uint32 away_score
# One of the PHASE_* constants.
uint8 phase
# Game ends when elapsed reaches this, seconds.
float64 time_limit
# Game ends when either team reaches this many goals.
uint32 goal_limit
