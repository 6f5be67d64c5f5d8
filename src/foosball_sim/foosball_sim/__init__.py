"""Table model, pymunk physics, game rules, match runner, synthetic camera and sim_node."""
