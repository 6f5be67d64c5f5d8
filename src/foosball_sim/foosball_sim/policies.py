"""Minimal policies of the simulator's own: idle and trivial opponents for tests, benchmarks
and demos. The thesis' agents live in foosball_agents."""

from __future__ import annotations

import numba
import numpy as np

from foosball_core.table import ROD_COUNT, Table
from foosball_core.types import Observation, RodTargets


class HoldPolicy:
    """Keeps every rod centred at one spin (BLOCK by default): the idle opponent."""

    def __init__(self, spin: float = 0.0) -> None:
        self._targets = RodTargets.hold(spin=spin)

    def act(self, observation: Observation) -> RodTargets:
        return self._targets


class TrackingBlocker:
    """Trivial blocker: each rod puts its nearest reachable player on the ball's y, in BLOCK."""

    def __init__(self, table: Table) -> None:
        self._players = np.array([rod.players for rod in table.rods])
        self._spacing = np.array([rod.spacing for rod in table.rods])
        self._travel = table.slide_travel.copy()
        self._centre_y = table.field.width / 2
        self._spin = np.full(ROD_COUNT, table.spin_presets.block)

    def act(self, observation: Observation) -> RodTargets:
        wanted = float(observation.ball_position[1]) - self._centre_y
        slide = np.empty(ROD_COUNT)
        _track(wanted, self._players, self._spacing, self._travel, slide)
        return RodTargets(slide, self._spin)


@numba.njit(cache=True)
def _track(wanted, players, spacing, travel, slide):  # pragma: no cover - compiled
    """TrackingBlocker's slides (into slide) for a ball at `wanted` (m from the centre line),
    compiled: the simulator benchmark runs two blockers every step."""
    for rod in range(players.shape[0]):
        # Player i sits at slide + (i - (players - 1) / 2) * spacing: take the nearest.
        half = (players[rod] - 1) / 2
        index = 0
        if spacing[rod] != 0.0:
            index = min(players[rod] - 1, max(0, round(wanted / spacing[rod] + half)))
        slide[rod] = min(travel[rod], max(-travel[rod], wanted - (index - half) * spacing[rod]))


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
