"""Game-AI agents: SB, IB, RS, EA, RHEA, DQN, their forward model, training and agent_node."""
