"""`python -m foosball_learning.envs [tables]`: the environments' step rates on this core
(throughput.benchmark, 8 tables unless given)."""

import sys

from foosball_learning.envs.throughput import benchmark

if __name__ == '__main__':
    tables = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    for name, rate in benchmark(tables).items():
        print(f'{name:12s} {rate:8.0f} env steps/s')
