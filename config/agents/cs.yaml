# Coordinate Search (the project's planner, foosball_agents.planners): every rod alone tries
# every slide on a grid with each spin preset, the others on Interpolated Block's targets;
# a rod takes its best candidate when it beats IB's targets. The learned agent's teacher
# (docs/learning.md).
agent: cs
params:
  look_ahead: 0.25  # s simulated per candidate, as Random Search (thesis Table 3.2)
  resolution: 0.02  # m between slide candidates: 34 + 22 + 10 + 14 positions x 3 spins
  min_gain: 0.1  # eq. 3.1 fitness (m^2) a change must gain over IB's targets: smaller gains
  # are mostly look-ahead noise, and labels that follow them are hard to imitate
  goal_weight: 5.0  # eq. 3.1
