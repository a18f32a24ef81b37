"""Ground truth for tests, benchmarks and notebooks: synthetic planning tasks with known answers.

Nothing in the planner, the estimator or the controller imports this package.
"""
