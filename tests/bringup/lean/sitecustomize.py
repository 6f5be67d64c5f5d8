"""Makes the modules named in $FOOSBALL_BLOCKED_MODULES unimportable in every Python process
started with this directory on PYTHONPATH: a table computer without the laboratory's
libraries (tests/bringup/test_lean_table.py)."""

import importlib.abc
import os
import sys

BLOCKED = frozenset(filter(None, os.environ.get('FOOSBALL_BLOCKED_MODULES', '').split(',')))


class TableComputerFinder(importlib.abc.MetaPathFinder):
    """Refuses the blocked top-level modules as if they were not installed."""

    def find_spec(self, name, path=None, target=None):
        if name.partition('.')[0] in BLOCKED:
            raise ModuleNotFoundError(f'No module named {name!r} (not on the table computer)',
                                      name=name)
        return None


if BLOCKED:
    sys.meta_path.insert(0, TableComputerFinder())
