# Thesis chapter 5, Figure 5.1: every agent against every agent (itself included), 100 games
# per ordered pair, each ending after 120 s or 10 goals.
#   foosball tournament --config config/experiments/figure_5_1.yaml
kind: tournament
entrants: [sb, ib, rs, ea, rhea]
games: 100
seed: 0
time_limit: 120.0
goal_limit: 10
