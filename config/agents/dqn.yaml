# A trained checkpoint (foosball_agents.learned, docs/learning.md): four rod networks that
# choose greedily. The default is the project's learned agent, committed under models/.
# agent_node's `checkpoint` parameter overrides the path.
agent: dqn
params:
  checkpoint: models/learned.npz  # models/learned.pt exported: plays without torch
