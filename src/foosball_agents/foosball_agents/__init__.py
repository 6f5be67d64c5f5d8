"""Game-AI agents: SB, IB, RS, EA, RHEA, the learned agent, their forward model and agent_node."""
