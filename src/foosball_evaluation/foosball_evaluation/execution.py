"""Running many games: serially, on a local process pool, or on a Ray cluster, resumably.

Results go to a JSONL file one row per finished game, appended and flushed to disk as each
game finishes, so an interrupted run (Ctrl-C, kill -9, a crash) loses no finished game;
running the same command again plays only the games whose keys are missing.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from tqdm import tqdm

from foosball_evaluation.game import GameSpec, play_game

BACKENDS = ('serial', 'process', 'ray')


class ResultStore:
    """Append-only JSONL of game rows, tolerant of a last line cut short by a kill."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def load(self) -> dict[str, dict]:
        """Rows by key. A truncated last line (a write cut by kill -9) is dropped from the
        file with a warning; any other malformed line is an error naming its number."""
        if not self.path.exists():
            return {}
        rows: dict[str, dict] = {}
        data = self.path.read_bytes()
        lines = data.split(b'\n')
        complete, tail = lines[:-1], lines[-1]
        for number, line in enumerate(complete, start=1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as error:
                raise ValueError(f'{self.path}:{number}: not a JSON row ({error})') from error
            rows[row['key']] = row
        if tail.strip():
            try:
                row = json.loads(tail)
                rows[row['key']] = row
                self._write_raw(b'\n')  # complete the line so appends start afresh
            except json.JSONDecodeError:
                print(f'{self.path}: dropping a truncated last row ({len(tail)} bytes)',
                      file=sys.stderr)
                with open(self.path, 'r+b') as stream:
                    stream.truncate(len(data) - len(tail))
        return rows

    def append(self, row: dict) -> None:
        self._write_raw((json.dumps(row, sort_keys=True) + '\n').encode())

    def _write_raw(self, data: bytes) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, 'ab') as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())


def run_games(specs: list[GameSpec], store: ResultStore, backend: str = 'process',
              workers: int | None = None, address: str | None = None,
              table_path: str | None = None, progress: bool = True) -> list[dict]:
    """Play the specs whose keys the store lacks; return all rows of the specs, in order."""
    if backend not in BACKENDS:
        raise ValueError(f'backend must be one of {BACKENDS}, not {backend!r}')
    done = store.load()
    pending = [spec for spec in specs if spec.key not in done]
    bar = tqdm(total=len(specs), initial=len(specs) - len(pending), unit='game',
               disable=not progress, dynamic_ncols=True, smoothing=0.05)

    def finished(row: dict) -> None:
        store.append(row)
        done[row['key']] = row
        bar.update(1)

    try:
        if pending:
            runner = {'serial': _run_serial, 'process': _run_pool, 'ray': _run_ray}[backend]
            runner(pending, finished, workers, address, table_path)
    finally:
        bar.close()
    return [done[spec.key] for spec in specs]


def _run_serial(specs: Iterable[GameSpec], finished: Callable[[dict], None], workers,
                address, table_path) -> None:
    for spec in specs:
        finished(play_game(spec, table_path))


def _run_pool(specs: list[GameSpec], finished: Callable[[dict], None], workers: int | None,
              address, table_path) -> None:
    """A process pool sized to the cores; each worker is pinned to a single BLAS thread."""
    workers = workers or len(os.sched_getaffinity(0))
    with ProcessPoolExecutor(max_workers=workers, initializer=_single_threaded) as pool:
        queue = iter(specs)
        running = set()
        try:
            # Keep a short queue per worker, so that Ctrl-C leaves little work to cancel.
            for spec in queue:
                running.add(pool.submit(play_game, spec, table_path))
                if len(running) >= 2 * workers:
                    break
            while running:
                completed, running = wait(running, return_when=FIRST_COMPLETED)
                for future in completed:
                    finished(future.result())
                    spec = next(queue, None)
                    if spec is not None:
                        running.add(pool.submit(play_game, spec, table_path))
        except BaseException:
            for future in running:
                future.cancel()
            raise


def _single_threaded() -> None:
    os.environ['OMP_NUM_THREADS'] = '1'
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _run_ray(specs: list[GameSpec], finished: Callable[[dict], None], workers,
             address: str | None, table_path) -> None:
    """The same games as Ray tasks; `address` is a running cluster's, or None to start a
    local one (or attach to RAY_ADDRESS)."""
    try:
        import ray
    except ImportError as error:
        raise RuntimeError('the ray backend needs Ray: pip install "ray>=2.40"') from error
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 **({'num_cpus': workers} if workers and not address else {}))
    remote_game = ray.remote(num_cpus=1)(play_game)
    try:
        pending = {remote_game.remote(spec, table_path) for spec in specs}
        while pending:
            ready, remaining = ray.wait(list(pending), num_returns=1)
            pending = set(remaining)
            for reference in ready:
                finished(ray.get(reference))
    finally:
        if started_here:
            ray.shutdown()
