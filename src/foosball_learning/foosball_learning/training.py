"""What the project's training algorithms share (`foosball train`, docs/learning.md): configs
with `--set` overrides, the run directory, the CSV log, seeding, resumable state files, a
progress bar, evaluation of a checkpoint against reference agents, and the training plots.

A run directory:

    config.yaml                the resolved configuration (a resume checks it is unchanged)
    log.csv                    one row per training session, appended and flushed
    checkpoints/step_<N>.pt    networks checkpoints (networks.save_checkpoint), latest.pt
    state.pt                   everything a resume needs, written atomically
    plots/loss.png, plots/evaluation.png

Log columns the plots know: `step`, `loss` and any `loss_<rod>`, and per evaluation
opponent `<name>_win_rate`, `<name>_ags` (Average Goal Speed, eq. 2.2) and
`<name>_dominance`; a cell is empty where a session had no evaluation.
"""

from __future__ import annotations

import csv
import io
import multiprocessing
import os
import signal
import tempfile
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from foosball_core.config import (
    ConfigError,
    apply_overrides,
    config_from_mapping,
    deep_copy,
    load_config,
    load_yaml_mapping,
)

__all__ = [
    'CSVLogger',
    'ConfigError',
    'Evaluation',
    'RunDirectory',
    'StopSignals',
    'apply_overrides',
    'config_from_mapping',
    'evaluate_checkpoint',
    'evaluation_row',
    'load_config',
    'load_state',
    'plot_training',
    'progress_bar',
    'read_log',
    'restore_rng_states',
    'rng_states',
    'save_state',
    'seed_everything',
]

EVALUATION_METRICS = ('win_rate', 'ags', 'dominance')  # log columns per opponent


# --- configuration -------------------------------------------------------------------------


# --- run directory, log, state --------------------------------------------------------------


@dataclass(frozen=True)
class RunDirectory:
    """The files of one training run (layout: module docstring)."""

    path: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, 'path', Path(self.path))

    @property
    def config(self) -> Path:
        return self.path / 'config.yaml'

    @property
    def log(self) -> Path:
        return self.path / 'log.csv'

    @property
    def state(self) -> Path:
        return self.path / 'state.pt'

    @property
    def checkpoints(self) -> Path:
        return self.path / 'checkpoints'

    @property
    def latest(self) -> Path:
        return self.checkpoints / 'latest.pt'

    @property
    def plots(self) -> Path:
        return self.path / 'plots'

    def checkpoint(self, step: int) -> Path:
        return self.checkpoints / f'step_{step}.pt'

    def prepare(self, config: Mapping[str, Any], resume: bool) -> None:
        """Create the directory and write config.yaml. A new run refuses a directory that
        already holds one; a resume refuses a configuration that differs from the stored
        one (naming the options that differ)."""
        self.path.mkdir(parents=True, exist_ok=True)
        config = deep_copy(config)
        if resume and self.config.is_file():
            stored = load_yaml_mapping(self.config)
            changed = _differences(stored, config)
            if changed:
                raise ConfigError(f'{self.config} differs from this configuration in '
                                 f'{", ".join(changed)}; resume with the same configuration '
                                 'or start another --run-dir')
            return
        if not resume and (self.state.exists() or self.log.exists()):
            raise FileExistsError(f'{self.path} already holds a training run; pass --resume '
                                  'to continue it or choose another --run-dir')
        _write_atomic(self.config, yaml.safe_dump(config, sort_keys=False).encode())


def _differences(old: Mapping, new: Mapping, prefix: str = '') -> list[str]:
    keys = sorted(set(old) | set(new))
    changed = []
    for key in keys:
        a, b = old.get(key), new.get(key)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            changed += _differences(a, b, f'{prefix}{key}.')
        elif a != b:
            changed.append(f'{prefix}{key} ({a!r} -> {b!r})')
    return changed


def _write_atomic(path: Path, data: bytes) -> None:
    partial = path.with_name(path.name + '.partial')
    with open(partial, 'wb') as stream:
        stream.write(data)
        stream.flush()
        os.fsync(stream.fileno())
    partial.replace(path)


class CSVLogger:
    """Appends rows to a CSV file: the header once, every row flushed as it is written, so
    an interrupted run keeps its rows and a resumed one continues the same file."""

    def __init__(self, path: str | Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        if self.path.is_file() and self.path.stat().st_size:
            with open(self.path, newline='') as stream:
                header = next(csv.reader(stream), [])
            if header != self.columns:
                raise ValueError(f'{self.path} has columns {header}, expected {self.columns}')
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, 'w', newline='') as stream:
                csv.writer(stream).writerow(self.columns)

    def log(self, row: Mapping[str, Any]) -> None:
        unknown = sorted(set(row) - set(self.columns))
        if unknown:
            raise ValueError(f'unknown log columns {unknown}')
        with open(self.path, 'a', newline='') as stream:
            csv.DictWriter(stream, self.columns).writerow(
                {key: _cell(value) for key, value in row.items()})
            stream.flush()

    def truncate_after(self, step: int) -> None:
        """Drop rows logged after `step` (written after the state a resume starts from)."""
        rows = [row for row in read_log(self.path) if float(row['step']) <= step]
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, self.columns, lineterminator='\n')
        writer.writeheader()
        writer.writerows(rows)
        _write_atomic(self.path, buffer.getvalue().encode())


def _cell(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return f'{float(value):.6g}'
    return value


def read_log(path: str | Path) -> list[dict[str, str]]:
    """The rows of a log.csv as dicts of strings ('' where a cell is empty)."""
    path = Path(path)
    if not path.is_file():
        return []
    with open(path, newline='') as stream:
        return list(csv.DictReader(stream))


def seed_everything(seed: int) -> np.random.Generator:
    """The one way runs are seeded: torch's global generator and a numpy Generator, both
    from the config's seed. Everything random in a run draws from these two."""
    import torch

    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def rng_states(rng: np.random.Generator) -> dict[str, Any]:
    """The numpy Generator's and torch's generator states, for state.pt."""
    import torch

    return {'numpy': rng.bit_generator.state, 'torch': torch.get_rng_state()}


def restore_rng_states(rng: np.random.Generator, states: Mapping[str, Any]) -> None:
    import torch

    rng.bit_generator.state = states['numpy']
    torch.set_rng_state(states['torch'])


def save_state(path: str | Path, state: Mapping[str, Any]) -> Path:
    """Write a resume state atomically (a .partial file renamed over the old one, so a kill
    leaves the previous state intact). numpy arrays are stored as tensors."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + '.partial')
    torch.save(_to_tensors(state), partial)
    partial.replace(path)
    return path


def load_state(path: str | Path) -> dict[str, Any]:
    """A state written by save_state (its arrays come back as torch tensors, which
    np.asarray reads without a copy)."""
    import torch

    return torch.load(Path(path), map_location='cpu', weights_only=True)


def _to_tensors(value: Any) -> Any:
    import torch

    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, Mapping):
        return {key: _to_tensors(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_to_tensors(item) for item in value)
    return value


class StopSignals:
    """SIGINT and SIGTERM as a request to stop (`requested`), which the training loop checks
    at points where its state is consistent, saves it and stops; a second SIGINT interrupts
    at once. Outside the main thread, signals are left alone."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame) -> None:
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}


def progress_bar(total: int, initial: int = 0, enabled: bool = True, unit: str = 'step',
                 description: str = ''):
    """The training progress bar (tqdm; disabled: a no-op bar with the same methods)."""
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=unit, unit_scale=True, desc=description,
                disable=not enabled, dynamic_ncols=True, smoothing=0.05)


# --- evaluation ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Evaluation:
    """A checkpoint's results against one opponent (thesis 2.2.4 metrics, means over games;
    the learner plays home in even games and away in odd ones)."""

    opponent: str
    games: int
    win_rate: float
    draw_rate: float
    loss_rate: float
    goals_for: float
    goals_against: float
    average_goal_speed: float
    dominance: float


def evaluate_checkpoint(checkpoint, opponents: Sequence[str] = ('sb', 'ib'), games: int = 10,
                        game_seconds: float = 60.0, seed: int = 0, workers: int = 1,
                        table_path: str | None = None,
                        address: str | None = None) -> dict[str, Evaluation]:
    """Play a checkpoint (a path, or QNetworks saved to a temporary file) through the 'dqn'
    registry agent against each opponent, in the games of `foosball match
    dqn:checkpoint=PATH OPPONENT --games N --swap --seed SEED` (foosball_evaluation.game: game
    g has seed SEED + g, the learner home in even games). workers > 1: a process pool;
    address: on that Ray cluster instead ('local': a local Ray; docs/cluster.md), the
    checkpoint shipped to its workers."""
    from foosball_agents.networks import QNetworks, save_checkpoint
    from foosball_core.table import load_table
    from foosball_evaluation.game import Entrant, play_game, series

    goal_limit = load_table(table_path).rules.goal_limit
    with tempfile.TemporaryDirectory(prefix='foosball-eval-') as scratch:
        if isinstance(checkpoint, QNetworks):
            checkpoint = save_checkpoint(Path(scratch) / 'networks.pt', checkpoint)
        learner = Entrant('dqn', {'checkpoint': str(checkpoint)}, 'dqn')
        specs = [spec for opponent in opponents
                 for spec in series(learner, Entrant(opponent), games, seed, True,
                                    game_seconds, goal_limit)]
        if address is not None:
            from foosball_evaluation.execution import run_games

            rows = run_games(specs, None, 'ray', workers, address, table_path, progress=False)
        elif workers > 1 and len(specs) > 1:
            context = multiprocessing.get_context('spawn')  # no fork of a torch process
            with ProcessPoolExecutor(workers, mp_context=context,
                                     initializer=_single_threaded) as pool:
                rows = list(pool.map(play_game, specs, [table_path] * len(specs)))
        else:
            rows = [play_game(spec, table_path) for spec in specs]
    evaluations = {}
    for number, opponent in enumerate(opponents):
        games_played = slice(number * games, (number + 1) * games)  # specs: opponent by opponent
        views = [row[('home' if spec.home is learner else 'away') + '_metrics']
                 for spec, row in zip(specs[games_played], rows[games_played], strict=True)]
        outcomes = [view['result'] for view in views]
        evaluations[opponent] = Evaluation(
            opponent=opponent, games=len(views),
            win_rate=outcomes.count('win') / len(views),
            draw_rate=outcomes.count('draw') / len(views),
            loss_rate=outcomes.count('loss') / len(views),
            goals_for=float(np.mean([view['goals_for'] for view in views])),
            goals_against=float(np.mean([view['goals_against'] for view in views])),
            average_goal_speed=float(np.mean([view['average_goal_speed'] for view in views])),
            dominance=float(np.mean([view['dominance'] for view in views])))
    return evaluations


def _single_threaded() -> None:
    import torch

    torch.set_num_threads(1)


def evaluation_row(evaluations: Mapping[str, Evaluation]) -> dict[str, float]:
    """The log cells of an evaluation: `<opponent>_win_rate`, `_ags`, `_dominance`."""
    row = {}
    for opponent, result in evaluations.items():
        row[f'{opponent}_win_rate'] = result.win_rate
        row[f'{opponent}_ags'] = result.average_goal_speed
        row[f'{opponent}_dominance'] = result.dominance
    return row


def evaluation_columns(opponents: Sequence[str]) -> list[str]:
    return [f'{opponent}_{metric}' for opponent in opponents for metric in EVALUATION_METRICS]


# --- plots ---------------------------------------------------------------------------------


def plot_training(run_dir: str | Path) -> list[Path]:
    """Figures like the thesis' 4.3 to 4.12 from a run's log.csv: plots/loss.png (training
    loss over environment steps, overall and per rod) and plots/evaluation.png (win rate,
    Average Goal Speed and dominance against each evaluation opponent). Returns the files
    written (none without rows)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    run = RunDirectory(Path(run_dir))
    rows = read_log(run.log)
    if not rows:
        return []
    run.plots.mkdir(parents=True, exist_ok=True)
    written = []

    def series(column: str) -> tuple[np.ndarray, np.ndarray]:
        pairs = [(float(row['step']), float(row[column])) for row in rows
                 if row.get(column) not in (None, '')]
        if not pairs:
            return np.empty(0), np.empty(0)
        steps, values = np.array(pairs).T
        return steps, values

    loss_columns = [column for column in rows[0] if column.startswith('loss')]
    figure, axes = plt.subplots(figsize=(8, 4.5))
    for column in loss_columns:
        steps, values = series(column)
        if len(steps):
            axes.plot(steps, values, label=column, linewidth=2 if column == 'loss' else 0.8)
    axes.set_xlabel('environment steps')
    axes.set_ylabel('training loss')
    if any(len(series(column)[0]) for column in loss_columns):
        positive = all((series(column)[1] > 0).all() for column in loss_columns)
        if positive:
            axes.set_yscale('log')
        axes.legend()
    axes.set_title('Training loss')
    axes.grid(alpha=0.3)
    figure.tight_layout()
    path = run.plots / 'loss.png'
    figure.savefig(path, dpi=100)
    plt.close(figure)
    written.append(path)

    opponents = sorted({column[:-len('_ags')] for column in rows[0] if column.endswith('_ags')})
    evaluated = [opponent for opponent in opponents if len(series(f'{opponent}_ags')[0])]
    if evaluated:
        figure, axes = plt.subplots(1, 3, figsize=(13, 4))
        titles = {'win_rate': 'win rate', 'ags': 'Average Goal Speed', 'dominance': 'dominance'}
        for index, metric in enumerate(EVALUATION_METRICS):
            for opponent in evaluated:
                steps, values = series(f'{opponent}_{metric}')
                axes[index].plot(steps, values, marker='o', label=f'vs {opponent.upper()}')
            axes[index].set_xlabel('environment steps')
            axes[index].set_title(titles[metric])
            axes[index].grid(alpha=0.3)
            axes[index].legend()
        figure.tight_layout()
        path = run.plots / 'evaluation.png'
        figure.savefig(path, dpi=100)
        plt.close(figure)
        written.append(path)
    return written
