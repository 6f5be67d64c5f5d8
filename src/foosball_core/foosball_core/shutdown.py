"""Telling a shutdown race from a real error in a node's main().

A SIGINT can land while rclpy converts a message inside the executor; the KeyboardInterrupt
then surfaces as a RuntimeError from rclpy's internals instead. Installed before rclpy.init(),
these handlers are the ones rclpy chains to, so a node can ask whether a shutdown signal came.
"""

from __future__ import annotations

import signal


class ShutdownSignals:
    """Records SIGINT and SIGTERM; SIGINT still raises KeyboardInterrupt as by default."""

    def __init__(self) -> None:
        self.received: int | None = None
        signal.signal(signal.SIGINT, self._on_interrupt)
        signal.signal(signal.SIGTERM, self._on_terminate)

    def _on_interrupt(self, signum, frame) -> None:
        self.received = signum
        raise KeyboardInterrupt

    def _on_terminate(self, signum, frame) -> None:
        self.received = signum  # rclpy itself shuts the context down on SIGTERM
