"""Greedy choices of the rod networks for many tables at once: the DQN's data collection."""

from __future__ import annotations

import numpy as np
import torch

from foosball_agents.networks import QNetworks, fold_rod_network


class BatchedInference:
    """Greedy choices of the four rod networks for a batch of states (data collection on many
    tables at once), as fast as possible on one core.

    Fully connected networks fold as InferencePolicy does (batch norm and eq. 4.3 into the
    matrices), with the four rods stacked so that each layer is one batched matrix product
    (torch.baddbmm; numpy's stacked matmul is several times slower at these sizes). Rods
    with fewer choices (absolute actions) are padded with -inf. The folded matrices are a
    snapshot: build a new BatchedInference after the weights change. Networks with
    convolutions run the live networks in eval mode, in torch's inference mode.
    """

    def __init__(self, networks: QNetworks) -> None:
        self.networks = networks
        self.action_counts = networks.action_counts
        self.width = max(self.action_counts)
        self._layers: list[tuple[torch.Tensor, torch.Tensor]] | None = None
        if networks.config.convolution:
            return
        was_training = networks.training
        networks.eval()
        folded = [fold_rod_network(rod) for rod in networks.rods]
        networks.train(was_training)
        self._layers = []
        for depth in range(len(folded[0])):
            weights = [rod[depth][0] for rod in folded]
            biases = [rod[depth][1] for rod in folded]
            if depth == len(folded[0]) - 1:  # the Q heads: pad to the widest
                weights = [np.pad(w, ((0, self.width - len(w)), (0, 0))) for w in weights]
                biases = [np.pad(b, (0, self.width - len(b)), constant_values=-np.inf)
                          for b in biases]
            self._layers.append(
                (torch.from_numpy(np.ascontiguousarray(np.stack(weights).transpose(0, 2, 1))),
                 torch.from_numpy(np.stack(biases)[:, None, :])))

    @torch.inference_mode()
    def _q(self, states: torch.Tensor) -> torch.Tensor:
        if self._layers is None:
            networks = self.networks
            was_training = networks.training
            networks.eval()
            values = networks(states)
            networks.train(was_training)
            out = torch.full((len(values), len(states), self.width), -torch.inf)
            for rod, q in enumerate(values):
                out[rod, :, :q.shape[1]] = q
            return out
        activation = states.expand(len(self._layers[0][0]), *states.shape)
        for weight, bias in self._layers[:-1]:
            activation = torch.baddbmm(bias, activation, weight).relu_()
        weight, bias = self._layers[-1]
        return torch.baddbmm(bias, activation, weight)

    def q_values(self, states: np.ndarray) -> np.ndarray:
        """(4, B, max choices) float32 Q-values for (B, input) states; padding is -inf."""
        return self._q(torch.from_numpy(np.asarray(states, dtype=np.float32))).numpy()

    def greedy(self, states: np.ndarray) -> np.ndarray:
        """(B, 4) int64 argmax choices."""
        states = torch.from_numpy(np.asarray(states, dtype=np.float32))
        return self._q(states).argmax(dim=-1).T.numpy()
