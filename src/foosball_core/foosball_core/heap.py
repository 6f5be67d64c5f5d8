"""The garbage collector out of the 120 Hz loop's way, for nodes and benchmarks alike."""

from __future__ import annotations

import gc


def settle_heap() -> None:
    """Collect the start-up's garbage once, then move every surviving object out of the
    collector's reach (gc.freeze): a full collection walks every object alive and took
    90-290 ms on this machine with numba and an agent loaded, inside whichever callback it
    fell on (an agent's decision over the 8.3 ms frame). Later collections see only the objects
    made afterwards; frozen objects are still freed when their last reference goes."""
    gc.collect()
    gc.freeze()
