"""The foosball command line and the launcher for the YAML launch files."""
