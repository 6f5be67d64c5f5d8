"""Where the project's data files are: the configuration tree and the committed models.

In a checkout they are `config/` and `models/` at its root; in an install space (colcon, on
the table computer) they are in the packages' share directories, found through the ament
index: `share/foosball_core/config`, `share/foosball_agents/models`, ... So the nodes run
from the install space alone, wherever the checkout is or whether it exists.
"""

from __future__ import annotations

import os
from pathlib import Path

CONFIG_PACKAGE = 'foosball_core'  # whose share/<package>/config holds the configuration tree


def package_share(package: str) -> Path | None:
    """share/<package> of the install space that holds it (ament index), or None."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError):
        return None


def checkout_root() -> Path | None:
    """The checkout this file lies in (the directory holding config/table.yaml), or None."""
    for parent in Path(__file__).resolve().parents:
        if (parent / 'config' / 'table.yaml').is_file():
            return parent
    return None


def config_dir() -> Path:
    """The configuration tree: $FOOSBALL_CONFIG_DIR, else share/foosball_core/config of the
    install space, else the config/ of the checkout this file lies in."""
    env = os.environ.get('FOOSBALL_CONFIG_DIR')
    if env:
        return Path(env)
    share = package_share(CONFIG_PACKAGE)
    if share is not None and (share / 'config' / 'table.yaml').is_file():
        return share / 'config'
    root = checkout_root()
    if root is not None:
        return root / 'config'
    raise FileNotFoundError(
        'the configuration (config/table.yaml) was found neither in $FOOSBALL_CONFIG_DIR, nor '
        f'in share/{CONFIG_PACKAGE}/config of a sourced install space, nor in a checkout: '
        'source install/setup.bash (or scripts/env.sh in the checkout)')


def data_file(relative: str | Path, package: str) -> Path:
    """A committed data file named relative to the project root (`models/learned.npz`): the
    one beside the configuration tree in use (the checkout's), else `package`'s share
    directory's. FileNotFoundError names every place looked in."""
    relative = Path(relative)
    places = [config_dir().parent / relative]
    share = package_share(package)
    if share is not None:
        places.append(share / relative)
    for place in places:
        if place.is_file():
            return place
    raise FileNotFoundError(f'{relative} found in none of: ' + ', '.join(map(str, places)))
