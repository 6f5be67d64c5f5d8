# Parameters file of the launch tests: overrides sim_node's defaults.
/**:
  ros__parameters:
    mode: realtime
    goal_limit: 3
    seed: 11
