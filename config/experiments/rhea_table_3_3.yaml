# Thesis section 3.2.2, Table 3.3: the RHEA's hyperparameter experiments, against IB, 100 games
# per value (Figures 3.11 to 3.13).
#   foosball experiment --config config/experiments/rhea_table_3_3.yaml
kind: experiment
agent: rhea
opponent: ib
games: 100
seed: 0
time_limit: 120.0
goal_limit: 10
base_params:   # Table 3.3, "Experiment Default"
  population: 20
  children: 20
  generations: 4
  look_ahead: 0.25
  macro_action: 1
  mutation_rate: 0.5
  diversity: 0.1
sweeps:
  - {parameter: population, values: [10, 20, 30, 40, 50]}
  - {parameter: children, values: [10, 20, 30, 40, 50]}
  - {parameter: generations, values: [1, 2, 3, 4]}
  - {parameter: look_ahead, values: [0.05, 0.1, 0.25, 0.5]}
  - {parameter: macro_action, values: [1, 2, 3, 4]}
  - {parameter: mutation_rate, values: [0.0, 0.2, 0.5, 0.8]}
  - {parameter: diversity, values: [0.0, 0.1, 0.3, 0.5]}
