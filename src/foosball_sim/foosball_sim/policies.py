"""Minimal policies of the simulator's own: idle and trivial opponents for tests, benchmarks
and demos. The thesis' agents live in foosball_agents."""

from __future__ import annotations

import numpy as np

from foosball_sim.table import ROD_COUNT, Table
from foosball_sim.types import Observation, RodTargets


class HoldPolicy:
    """Keeps every rod centred at one spin (BLOCK by default): the idle opponent."""

    def __init__(self, spin: float = 0.0) -> None:
        self._targets = RodTargets.hold(spin=spin)

    def act(self, observation: Observation) -> RodTargets:
        return self._targets


class TrackingBlocker:
    """Trivial blocker: each rod puts its nearest reachable player on the ball's y, in BLOCK."""

    def __init__(self, table: Table) -> None:
        self._rods = [(rod.players, rod.spacing, rod.travel) for rod in table.rods]
        self._centre_y = table.field.width / 2
        self._spin = np.full(ROD_COUNT, table.spin_presets.block)

    def act(self, observation: Observation) -> RodTargets:
        wanted = float(observation.ball_position[1]) - self._centre_y
        slide = []
        for players, spacing, travel in self._rods:
            # Player i sits at slide + (i - (players - 1) / 2) * spacing: take the nearest.
            half = (players - 1) / 2
            index = min(players - 1, max(0, round(wanted / spacing + half))) if spacing else 0
            slide.append(min(travel, max(-travel, wanted - (index - half) * spacing)))
        return RodTargets(np.array(slide), self._spin)


class ScriptedPolicy:
    """Deterministic open-loop targets from the step number: a reproducible test opponent
    that sweeps its rods and swings through the spin presets."""

    def __init__(self, table: Table, period_steps: int = 90) -> None:
        self._travel = table.slide_travel
        presets = table.spin_presets
        self._spins = (presets.block, presets.shoot, presets.avoid, presets.block)
        self._period = period_steps

    def act(self, observation: Observation) -> RodTargets:
        phase = (observation.step % self._period) / self._period
        slide = self._travel * np.sin(2 * np.pi * (phase + np.arange(ROD_COUNT) / ROD_COUNT))
        spin = self._spins[(observation.step // (self._period // 3)) % len(self._spins)]
        return RodTargets(slide, np.full(ROD_COUNT, spin))
