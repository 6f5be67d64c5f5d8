"""Learning: Gymnasium, PettingZoo and vector environments, the thesis DQN, imitation, training."""
