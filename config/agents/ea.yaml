# Evolutionary Algorithm (thesis 3.1.1) at Table 3.2's final values.
agent: ea
params:
  population: 20        # individuals drawn afresh each decision
  children: 10          # per generation
  generations: 1
  look_ahead: 0.05      # seconds simulated per evaluation
  macro_action: 1       # steps a decision is kept
  mutation_rate: 0.3    # probability per gene (polynomial mutation)
  tournament_size: 3
  sbx_eta: 15.0         # SBX distribution index
  mutation_eta: 20.0    # polynomial mutation distribution index
  goal_weight: 5.0      # eq. 3.1
