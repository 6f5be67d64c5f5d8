"""Train a learning agent from a YAML config (docs/learning.md); the YAML's `algorithm` picks
the trainer: 'dqn' (the thesis' DQN, foosball_learning.dqn), 'dagger' (imitation,
foosball_learning.imitation), 'ppo' (PPO from scratch, foosball_learning.ppo), 'league'
(PPO against a growing pool of opponents, foosball_learning.league) or 'ball_detector' (the
learned ball detector's network, foosball_learning.ball_detector; docs/vision.md).

examples:
  foosball train config/train/thesis_dqn.yaml                   the thesis' 2M-step run
  foosball train config/train/thesis_dqn.yaml --run-dir runs/train/goals --set reward=goals
  foosball train config/train/thesis_dqn.yaml --resume          continue after an interruption
  foosball train config/train/learned.yaml --backend ray --address 10.0.0.5:6379
                                     collection and evaluation games on a Ray cluster
  foosball train config/train/ball_detector.yaml                the ball detector's network

The run directory (default runs/train/<config name>) gets config.yaml, log.csv,
checkpoints/ (step_<N>.pt, latest.pt: load one with `agent: dqn`, `checkpoint: PATH`),
state.pt for --resume, and plots/. Ctrl-C saves the state and stops; --resume continues.
"""

from __future__ import annotations

import argparse
import importlib
import os
from pathlib import Path

# algorithm -> the module whose train(config_mapping, run_dir, resume=, progress=, address=)
# runs it.
TRAINERS = {
    'dqn': 'foosball_learning.dqn',
    'dagger': 'foosball_learning.imitation',
    'ppo': 'foosball_learning.ppo',
    'league': 'foosball_learning.league',  # PPO against a pool with PFSP (issue 27)
    'ball_detector': 'foosball_learning.ball_detector',
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('config', help='training YAML (config/train/*.yaml)')
    parser.add_argument('--run-dir', default=None,
                        help='where the run goes (default: runs/train/<config name>)')
    parser.add_argument('--resume', action='store_true',
                        help="continue the run directory's saved state")
    parser.add_argument('--set', dest='overrides', action='extend', nargs='+', default=[],
                        metavar='KEY=VALUE',
                        help='override options, e.g. --set reward=goals network.frames=4 '
                             '(values are YAML; dotted keys for network options)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--backend', choices=('process', 'ray'), default='process',
                        help='where evaluation (and DAgger collection) games run: local '
                             'processes (default; the config sets how many) or a Ray cluster; '
                             'the networks always train in this process')
    parser.add_argument('--address', default=None,
                        help="with --backend ray: the cluster's head, HOST:PORT on a node of "
                             "the cluster, or ray://HOST:10001 (docs/cluster.md); default: "
                             '$RAY_ADDRESS, else a local Ray')


def run(args: argparse.Namespace) -> int:
    from foosball_core.config import ConfigError, load_config

    try:
        config = load_config(args.config, args.overrides)
    except (ConfigError, OSError) as error:
        raise SystemExit(f'foosball train: {error}') from error
    run_dir = Path(args.run_dir) if args.run_dir else Path('runs/train') / Path(args.config).stem
    address = None
    if args.backend == 'ray':
        address = args.address or os.environ.get('RAY_ADDRESS') or 'local'
    elif args.address:
        raise SystemExit('foosball train: --address needs --backend ray')
    checkpoint = train(config, run_dir, resume=args.resume, progress=not args.no_progress,
                       address=address)
    print(f'run directory {run_dir}: final checkpoint {checkpoint}')
    return 0


def train(config: dict, run_dir: Path, resume: bool = False, progress: bool = True,
          address: str | None = None) -> Path:
    """Dispatch a config mapping to its algorithm's trainer (imported only when used);
    address: the Ray cluster for its games (None: local processes)."""
    algorithm = config.get('algorithm')
    if algorithm not in TRAINERS:
        raise SystemExit(f'foosball train: the config needs `algorithm:` one of '
                         f'{", ".join(TRAINERS)}, not {algorithm!r}')
    try:
        module = importlib.import_module(TRAINERS[algorithm])
    except ImportError as error:
        raise SystemExit(f'foosball train: algorithm {algorithm!r} is not available '
                         f'({error})') from error
    if not hasattr(module, 'train'):
        raise SystemExit(f'foosball train: {TRAINERS[algorithm]} has no train() yet')
    from foosball_core.config import ConfigError
    from foosball_evaluation.execution import ClusterError

    try:
        return module.train(config, run_dir, resume=resume, progress=progress, address=address)
    except (ConfigError, FileExistsError) as error:
        raise SystemExit(f'foosball train: {error}') from error
    except ClusterError as error:
        raise SystemExit(f'foosball train: {error}') from None
