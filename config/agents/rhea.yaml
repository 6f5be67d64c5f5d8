# Rolling Horizon EA (thesis 3.1.3) at Table 3.4's final values.
agent: rhea
params:
  population: 20
  children: 10
  generations: 3
  look_ahead: 0.25      # seconds; the plan holds look_ahead * 120 / macro_action actions
  macro_action: 1
  mutation_rate: 0.5    # probability per action (new rod, new spin or nudged slide)
  diversity: 0.1        # random newcomers per generation, share of the population
  tournament_size: 3
  slide_steps: 21       # relative slide values -10 ... +10
  slide_step: 0.004     # metres per relative slide value
  mutation_sigma: 3.0   # std (in slide values) of a slide nudge
  goal_weight: 5.0
