"""foosball_core.heap.settle_heap: the start-up's garbage collected, the rest frozen out of
the collector's reach (agent_node and `foosball bench agents` call it once set up)."""

from __future__ import annotations

import gc
import weakref

from foosball_core.heap import settle_heap


class Node:
    def __init__(self) -> None:
        self.partner: Node | None = None


def test_settling_collects_start_up_cycles_and_freezes_what_is_left():
    kept = [Node() for _ in range(1000)]
    first, second = Node(), Node()
    first.partner, second.partner = second, first  # a cycle only the collector frees
    gone = weakref.ref(first)
    del first, second
    gc.disable()  # no collection of its own before settle_heap's
    try:
        settle_heap()
        assert gone() is None
        assert gc.get_freeze_count() >= len(kept)
        assert not any(node is kept[0] for node in gc.get_objects())  # not walked again
    finally:
        gc.unfreeze()
        gc.enable()
