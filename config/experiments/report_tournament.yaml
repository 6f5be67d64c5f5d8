# The tournament of docs/results.md: Figure 5.1's set-up with as many games per ordered pair
# as this 2-core machine plays in about an hour.
#   foosball tournament --config config/experiments/report_tournament.yaml
kind: tournament
entrants: [sb, ib, rs, ea, rhea]
games: 32
seed: 2026
time_limit: 120.0
goal_limit: 10
