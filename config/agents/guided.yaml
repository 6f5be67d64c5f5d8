# Network-guided search (foosball_agents.guided, docs/learning.md): Random Search's random
# individuals, and beside them the learned network's targets, its per-rod checks (as the
# `learned` agent's) and its next-best choices per rod, all rolled out on the forward model;
# the fittest is played, judged against an opponent that blocks.
agent: guided
params:
  # models/learned.npz's network taught to one of 256 x 128 (config/train/guided_student.yaml,
  # exported: plays without torch): a fifth of the weights, the same held-out strength
  checkpoint: models/guided_student.npz
  look_ahead: 0.25  # s simulated per candidate (Random Search's)
  population: 8  # random individuals per decision (Random Search: 40; docs/learning.md)
  alternatives: 2  # the network's next-best choices per rod
  keep_previous: true  # last decision's targets among the candidates
  min_gain: 0.0  # eq. 3.1 fitness (m^2) the fittest must gain over the network's targets
  goal_weight: 5.0  # eq. 3.1
  # The rollout's opponent: blocker (its rods head for IB's targets in its place) or static
  # (held still, thesis 3.1.1). Selection games against RS, seeds 5000-5037: blocker 37-1-0,
  # static 12-1-7 on 5000-5019 (docs/learning.md).
  opponent_model: blocker
