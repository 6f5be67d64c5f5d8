"""The leaf package of the workspace: what every other foosball package shares."""
