"""The checks on the rod targets a consumer receives (sim_node, bridge_node), in one place.

Plain values in (the node reads team, slides and spins off its RodTargets message first), no
ROS: malformed targets (wrong team, wrong lengths, NaN or infinity) are rejected with a reason
the node logs and counts while it keeps the last valid targets; targets beyond the rods'
travel or spin limits are accepted with a warning, the consumer clamps them.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from foosball_core.table import ROD_COUNT, Table, Team
from foosball_core.types import RodTargets


@dataclass(frozen=True, slots=True)
class TargetsVerdict:
    """What to do with one message of targets: apply `targets` (None: rejected, keep the last
    valid ones) and log `warning` (empty: none) throttled per `warning_key`."""

    targets: RodTargets | None
    warning: str = ''
    warning_key: Hashable = None  # (team, problem): 'team', 'shape', 'non-finite', 'clamped'

    @property
    def rejected(self) -> bool:
        return self.targets is None


def check_rod_targets(table: Table, expected_team: Team, team: int, slide: Sequence[float],
                      spin: Sequence[float]) -> TargetsVerdict:
    """The verdict on targets for `team` that arrived on `expected_team`'s topic."""
    label = expected_team.label
    if team != expected_team:
        return _rejected(expected_team, 'team',
                         f'targets for team {team} arrived on the {label} topic')
    slide = np.asarray(slide, dtype=float)
    spin = np.asarray(spin, dtype=float)
    if slide.shape != (ROD_COUNT,) or spin.shape != (ROD_COUNT,):
        return _rejected(expected_team, 'shape', f'expected {ROD_COUNT} slides and spins, got '
                                                 f'{slide.shape} and {spin.shape}')
    if not (np.isfinite(slide).all() and np.isfinite(spin).all()):
        return _rejected(expected_team, 'non-finite',
                         f'non-finite targets: slide={slide.tolist()} spin={spin.tolist()}')
    targets = RodTargets(slide, spin)
    problems = _out_of_range(table, targets)
    if not problems:
        return TargetsVerdict(targets)
    return TargetsVerdict(targets, f'{label} targets clamped: {"; ".join(problems)}',
                          (expected_team, 'clamped'))


def _rejected(team: Team, problem: str, reason: str) -> TargetsVerdict:
    return TargetsVerdict(None, f'rejected {team.label} targets, holding the last valid ones: '
                                f'{reason}', (team, problem))


def _out_of_range(table: Table, targets: RodTargets) -> list[str]:
    """Descriptions of the targets beyond the rods' limits (they are clamped, not rejected)."""
    problems = []
    limits = table.limits
    for rod, spec in enumerate(table.rods):
        if abs(targets.slide[rod]) > spec.travel + 1e-9:
            problems.append(f'{spec.name} slide {targets.slide[rod]:.3f} beyond '
                            f'+-{spec.travel:.3f} m')
        if not limits.spin_min <= targets.spin[rod] <= limits.spin_max:
            problems.append(f'{spec.name} spin {targets.spin[rod]:.2f} outside '
                            f'[{limits.spin_min}, {limits.spin_max}] rad')
    return problems
