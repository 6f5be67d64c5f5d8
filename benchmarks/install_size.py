"""Install size of the table computer's set (requirements-table.lock) against the full set
(requirements.lock): the bytes each pinned distribution occupies in this venv, from its
RECORD (the workspace's own packages and the venv's interpreter excluded).

    python benchmarks/install_size.py
"""

from __future__ import annotations

import importlib.metadata
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def pins(lock: str) -> set[str]:
    lines = (ROOT / lock).read_text().splitlines()
    return {line.split('==')[0] for line in lines if '==' in line}


def installed_bytes(name: str) -> int:
    dist = importlib.metadata.distribution(name)
    total = 0
    for file in dist.files or ():
        path = Path(dist.locate_file(file))
        if path.is_file():
            total += path.stat().st_size
    return total


def main() -> int:
    sizes = {name: installed_bytes(name) for name in pins('requirements.lock')}
    table = pins('requirements-table.lock')
    full_total = sum(sizes.values())
    table_total = sum(sizes[name] for name in table)
    print(f'full set   {len(sizes):4d} distributions  {full_total / 2**20:8.1f} MiB')
    print(f'table set  {len(table):4d} distributions  {table_total / 2**20:8.1f} MiB  '
          f'({100 * table_total / full_total:.0f} % of the full set)')
    largest = sorted(((size, name) for name, size in sizes.items() if name not in table),
                     reverse=True)[:6]
    print('largest left out: ' + ', '.join(f'{name} {size / 2**20:.0f} MiB'
                                           for size, name in largest))
    return 0


if __name__ == '__main__':
    sys.exit(main())
