"""Export torch checkpoints to the .npz the table's agents load without torch
(foosball_agents.inference; networks.export_checkpoint does the work).

    python -m foosball_learning.export models/learned.pt models/ppo_residual.pt
    python -m foosball_learning.export runs/train/x/checkpoints/latest.pt -o mine.npz

Each checkpoint's export is written beside it (suffix .npz) unless -o names the file.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from foosball_agents.networks import export_checkpoint

__all__ = ['export_checkpoints', 'main']


def export_checkpoints(sources: Sequence[str | Path],
                       target: str | Path | None = None) -> list[Path]:
    """The exports written, one per checkpoint (target: only with a single checkpoint)."""
    if target is not None and len(sources) != 1:
        raise ValueError('an output path needs exactly one checkpoint')
    return [export_checkpoint(source, target) for source in sources]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m foosball_learning.export',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('checkpoints', nargs='+', help='torch checkpoints (.pt)')
    parser.add_argument('-o', '--output', help='the .npz to write (one checkpoint only)')
    args = parser.parse_args(argv)
    try:
        written = export_checkpoints(args.checkpoints, args.output)
    except (FileNotFoundError, ValueError) as error:
        print(f'export: {error}', file=sys.stderr)
        return 1
    for source, path in zip(args.checkpoints, written, strict=True):
        print(f'{source} -> {path} ({path.stat().st_size:,} bytes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
