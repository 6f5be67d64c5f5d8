"""Rate limiting for repeated warnings, keyed by what went wrong (not by the line that logs)."""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable


class WarningThrottle:
    """Lets one warning per key through every `period` seconds, counting the ones held back."""

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period = period
        self._clock = clock
        self._last: dict[Hashable, float] = {}
        self._suppressed: dict[Hashable, int] = {}

    def admit(self, key: Hashable) -> int | None:
        """None to stay quiet; else how many warnings of this key were held back since."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        self._last[key] = now
        return self._suppressed.pop(key, 0)
