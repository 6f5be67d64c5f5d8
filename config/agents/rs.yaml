# Random Search (thesis 3.1.2): the EA with no generations, 40 individuals, 0.25 s look-ahead.
agent: rs
params:
  population: 40
  generations: 0
  look_ahead: 0.25
  macro_action: 1
  goal_weight: 5.0
