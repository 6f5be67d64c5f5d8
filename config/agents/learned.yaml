# The learned agent (foosball_agents.learned.CheckedAgent, docs/learning.md): the network of
# the checkpoint proposes, the planners' forward model checks. Per rod, the network's slide
# with its two other spin presets and Interpolated Block's slide with all three are rolled
# out; a rod leaves the network's targets only for a clear gain. `dqn` plays the same
# checkpoint unchecked.
agent: learned
params:
  checkpoint: models/learned.npz  # models/learned.pt exported: plays without torch
  look_ahead: 0.2  # s simulated per candidate (Coordinate Search: 0.25; 0.2 keeps p99 under 1 ms)
  min_gain: 0.1  # eq. 3.1 fitness (m^2) a candidate must gain over the network's targets
  goal_weight: 5.0  # eq. 3.1
