"""The run plumbing the reinforcement-learning trainers share (dqn.train, ppo.train), so that
each algorithm reads top to bottom in its own module and this one holds only what every run
does alike: the YAML config with its `algorithm:` key and the options every trainer has, the
run directory (training.RunDirectory) with seeding and threads, the resume from state.pt,
the checkpoints, the end of a session (checkpoints, evaluation games and the log row when
due) and the stop on SIGINT or SIGTERM.

A trainer, in order:

    run = TrainingRun(config, run_dir, resume, STATE_FORMAT, evaluation_seed, cells, address)
    state = run.restore(Progress, log_columns, load=..., dump=..., describe=...)
    if not run.begin():                         # total_steps reached: nothing to do
        return ...
    ... its loop; after each session: run.end_session(row, network, counters) ...
    ... on a stop request: run.stop() (state.pt saved, KeyboardInterrupt)
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar, NoReturn, Protocol, TypeVar

import torch

from foosball_agents.networks import NetworkConfig, QNetworks, save_checkpoint
from foosball_agents.registry import AGENT_NAMES
from foosball_core.config import ConfigError, config_from_mapping, config_to_mapping
from foosball_core.table import load_table
from foosball_learning.training import (
    CSVLogger,
    Evaluation,
    RunDirectory,
    evaluate_checkpoint,
    load_state,
    plot_training,
    save_state,
    seed_everything,
)

__all__ = ['TrainerConfig', 'TrainingRun', 'require']


def require(condition: bool, message: str) -> None:
    """A config check: ConfigError(message) unless `condition` holds."""
    if not condition:
        raise ConfigError(message)


class TrainerConfig:
    """What a trainer's frozen config dataclass shares (a mixin: it adds no fields): YAML in
    and out with `algorithm: <name>` first, and the checks of the options every trainer has
    (seed, threads, total_steps, episode_seconds, eval_interval, eval_games, eval_seconds,
    eval_opponents, eval_workers, save_interval)."""

    algorithm: ClassVar[str]

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> Any:
        """From a YAML mapping (`algorithm:` allowed, naming this trainer); unknown keys are
        rejected."""
        algorithm = mapping.get('algorithm', cls.algorithm)
        require(algorithm == cls.algorithm,
                f'algorithm must be {cls.algorithm!r}, not {algorithm!r}')
        return config_from_mapping(cls, mapping, f'{cls.algorithm} config',
                                   nested={'network': NetworkConfig.from_dict},
                                   ignore=('algorithm',))

    def to_mapping(self) -> dict[str, Any]:
        """Every option as YAML values, `algorithm: <name>` first (run_dir/config.yaml)."""
        return {'algorithm': self.algorithm, **config_to_mapping(self)}

    def check_run_options(self) -> None:
        """The checks of the evaluation, saving and time options (ConfigError)."""
        for name in ('eval_interval', 'eval_games', 'save_interval'):
            require(getattr(self, name) >= 0, f'{name} must be >= 0')
        require(self.eval_seconds > 0 and self.episode_seconds > 0, 'seconds must be > 0')
        unknown = sorted(set(self.eval_opponents) - set(AGENT_NAMES))
        require(not unknown,
                f'unknown eval_opponents {unknown}; agents: {", ".join(AGENT_NAMES)}')


class RunProgress(Protocol):
    """What a trainer's Progress (saved in state.pt) holds at least."""

    step: int
    wall_seconds: float
    next_eval: int
    next_save: int


Progress = TypeVar('Progress', bound=RunProgress)


class TrainingRun:
    """One run's shared plumbing (module docstring): made, it has prepared the run directory
    (a new run refuses a used one, a resume a changed config), set torch's threads, loaded the
    table (`table`) and seeded the run's generator (`rng`), in that order.

    evaluation_seed: the first evaluation game's seed; evaluation_cells: an evaluation's log
    cells; address: the evaluation games on that Ray cluster instead of eval_workers
    processes (training.evaluate_checkpoint)."""

    def __init__(self, config: TrainerConfig, run_dir: str | Path, resume: bool,
                 state_format: str, evaluation_seed: int,
                 evaluation_cells: Callable[[dict[str, Evaluation]], dict[str, float]],
                 address: str | None = None) -> None:
        self.config, self.resume, self.state_format = config, resume, state_format
        self.evaluation_seed, self.evaluation_cells = evaluation_seed, evaluation_cells
        self.address = address
        self.directory = RunDirectory(Path(run_dir))
        self.directory.prepare(config.to_mapping(), resume)
        torch.set_num_threads(config.threads)
        self.table = load_table()
        self.rng = seed_everything(config.seed)
        self.started = time.monotonic()

    def restore(self, progress_type: type[Progress], columns: Sequence[str],
                load: Callable[[dict[str, Any]], None], dump: Callable[[], Mapping[str, Any]],
                describe: Callable[[Progress], str]) -> Progress:
        """Where the run stands: a fresh progress_type for a new run; on a resume (state.pt
        there) the saved one, the saved modules handed to `load` and the log's rows after the
        saved step dropped, said on stderr with `describe`'s counts. Opens the log with
        `columns`; `dump` gives the modules' states that state.pt stores."""
        config, directory = self.config, self.directory
        self.dump = dump
        self.progress = progress_type(next_eval=config.eval_interval or config.total_steps,
                                      next_save=config.save_interval or config.total_steps)
        self.logger = CSVLogger(directory.log, columns)
        if self.resume and directory.state.is_file():
            saved = load_state(directory.state)
            if saved.get('format') != self.state_format:
                raise ConfigError(f'{directory.state} is not a {self.state_format} file')
            load(saved)
            self.progress = progress_type(**saved['progress'])
            self.logger.truncate_after(self.progress.step)
            print(f'resuming {directory.path} at step {self.progress.step:,} '
                  f'({describe(self.progress)})', file=sys.stderr)
        return self.progress

    def begin(self) -> bool:
        """False, said on stderr, when the run has reached total_steps already; else True and
        the wall clock started (a resumed run's continuing from its saved wall_seconds)."""
        step = self.progress.step
        if step >= self.config.total_steps:
            print(f'{self.directory.path} has finished ({step:,} steps)', file=sys.stderr)
            return False
        self.started = time.monotonic() - self.progress.wall_seconds
        return True

    def elapsed(self) -> float:
        """Wall seconds of the run, over every part of a resumed one."""
        return time.monotonic() - self.started

    def save_checkpoints(self, network: QNetworks, counters: Mapping[str, int],
                         *extra: Path) -> None:
        """The network as checkpoints/step_<step>.pt, latest.pt and every `extra` path, its
        metadata the algorithm, step, `counters`, wall seconds and config."""
        step = self.progress.step
        metadata = {'algorithm': self.config.algorithm, 'step': step, **counters,
                    'wall_seconds': self.elapsed(), 'config': self.config.to_mapping()}
        for path in (self.directory.checkpoint(step), self.directory.latest, *extra):
            save_checkpoint(path, network, metadata)

    def save_state(self) -> None:
        """state.pt: the format, config, progress and the modules' states (`dump`)."""
        self.progress.wall_seconds = self.elapsed()
        save_state(self.directory.state, {
            'format': self.state_format, 'config': self.config.to_mapping(),
            'progress': dataclasses.asdict(self.progress), **self.dump()})

    def end_session(self, row: dict[str, Any], network: QNetworks,
                    counters: Mapping[str, int], final: Path | None = None
                    ) -> dict[str, Evaluation] | None:
        """After a session's games and updates: when due, the checkpoints (and `final` once
        total_steps is reached) and evaluation games (their cells into `row`); the row logged
        (its None cells left empty, `wall_seconds` the time now unless the row has it); when
        due, state.pt (after the row: a resume continues after this session) and the plots.
        Returns the evaluations, None where none was due."""
        config, progress = self.config, self.progress
        finished = progress.step >= config.total_steps
        evaluate = config.eval_games > 0 and (finished or progress.step >= progress.next_eval)
        due = evaluate or finished or progress.step >= progress.next_save
        if due:
            self.save_checkpoints(network, counters,
                                  *((final,) if finished and final is not None else ()))
        results = None
        if evaluate:
            results = evaluate_checkpoint(self.directory.checkpoint(progress.step),
                                          config.eval_opponents, config.eval_games,
                                          config.eval_seconds, seed=self.evaluation_seed,
                                          workers=config.eval_workers, address=self.address)
            row.update(self.evaluation_cells(results))
            while progress.next_eval <= progress.step:
                progress.next_eval += config.eval_interval or config.total_steps
        while progress.next_save <= progress.step:
            progress.next_save += config.save_interval or config.total_steps
        row.setdefault('wall_seconds', self.elapsed())
        self.logger.log({key: value for key, value in row.items() if value is not None})
        if due:
            self.save_state()
            plot_training(self.directory.path)
        return results

    def stop(self) -> NoReturn:
        """A stop request honoured where the state is whole: state.pt saved, the way to
        continue said on stderr, KeyboardInterrupt raised."""
        self.save_state()
        print(f'\nstopped at step {self.progress.step:,}: state saved to '
              f'{self.directory.state}; continue with --resume', file=sys.stderr)
        raise KeyboardInterrupt from None
