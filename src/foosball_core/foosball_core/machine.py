"""Which machine a benchmark ran on, and how fast it was while it ran.

Benchmark figures from two machines, or from one shared virtual machine at two times (its
speed drifts with its neighbours' load: 1.7 times within an hour was seen), cannot be
compared as they stand. Every `foosball bench` prints `machine_line()` first: the CPU, and
the time of a fixed pure-Python reference loop measured just then.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

REFERENCE_ADDITIONS = 200_000  # float additions in the reference loop
REFERENCE_REPEATS = 5  # its best time is taken


def cpu_model(cpuinfo: Path = Path('/proc/cpuinfo')) -> tuple[str, tuple[str, ...]]:
    """(the CPU's model name, its vector extensions that matter for the networks: AVX2,
    AVX-512, VNNI), from /proc/cpuinfo where there is one, else from `platform`."""
    try:
        lines = cpuinfo.read_text().splitlines()
    except OSError:
        lines = []
    fields = dict(line.split(':', 1) for line in lines if ':' in line)
    fields = {key.strip(): value.strip() for key, value in fields.items()}
    name = fields.get('model name') or platform.processor() or platform.machine() or 'unknown'
    flags = set(fields.get('flags', '').split())
    extensions = tuple(label for flag, label in (('avx2', 'AVX2'), ('avx512f', 'AVX-512'),
                                                 ('avx512_vnni', 'VNNI'))
                       if flag in flags)
    return name, extensions


def reference_ms(repeats: int = REFERENCE_REPEATS) -> float:
    """Milliseconds of REFERENCE_ADDITIONS float additions in a Python loop, best of
    `repeats`: the interpreter's speed on this core now (larger is slower)."""
    best = float('inf')
    for _ in range(repeats):
        started = time.perf_counter()
        total = 0.0
        for index in range(REFERENCE_ADDITIONS):
            total += index * 0.5
        best = min(best, time.perf_counter() - started)
    return best * 1000.0


def machine_line() -> str:
    """'machine: CPU (extensions), N cores for this process; reference loop X ms ...'."""
    name, extensions = cpu_model()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    features = f' ({", ".join(extensions)})' if extensions else ''
    return (f'machine: {name}{features}, {cores} core{"s" if cores != 1 else ""} for this '
            f'process; reference loop {reference_ms():.2f} ms (a pure-Python loop of '
            f'{REFERENCE_ADDITIONS:,} float additions, best of {REFERENCE_REPEATS}: compare '
            f'figures only where it is about the same)')
