"""Evaluation: the thesis metrics, the seeded game runner, tournaments, experiments, plots."""
