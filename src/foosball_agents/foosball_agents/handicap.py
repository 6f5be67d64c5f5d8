"""Handicap (thesis 4.1.12): any agent, fed observations a number of frames old."""

from __future__ import annotations

from collections import deque
from dataclasses import replace

from foosball_core.types import Observation, Policy, RodTargets


class Handicap:
    """Wraps a policy so that it decides on the observation from `frames` steps ago.

    Until that many frames have passed it sees the oldest one it has. The targets in the
    delayed observation are the current ones: an agent always knows what it last commanded.
    """

    def __init__(self, policy: Policy, frames: int) -> None:
        if frames < 0:
            raise ValueError(f'handicap frames must be >= 0, got {frames}')
        self.policy = policy
        self.frames = frames
        self._history: deque[Observation] = deque(maxlen=frames + 1)

    def act(self, observation: Observation) -> RodTargets:
        self._history.append(observation)
        delayed = self._history[0]
        if delayed is not observation:
            delayed = replace(delayed, targets=observation.targets)
        return self.policy.act(delayed)
