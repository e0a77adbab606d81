"""SIGINT and SIGTERM as a clean stop.

Inside `Interrupts()` the first signal is only recorded: the run stops at its next
`check()` (the main job checks between frames, so the state it checkpoints is the state of
its last frame). A second signal raises KeyboardInterrupt at once (a Simulation then rolls
its batch back, `Simulation.step`), except within `critical()`, where every signal waits
for the end of the block (a frame or a checkpoint being written is finished first).
"""

from __future__ import annotations

import contextlib
import signal
import threading

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


class Interrupts:
    def __init__(self):
        self.signum = None  # the signal that stopped the run
        self.count = 0  # signals received
        self._depth = 0
        self._pending = False
        self._old = {}

    def _handler(self, signum, frame):
        self.signum = signum
        self.count += 1
        if self._depth or self.count == 1:
            self._pending = True
        else:
            self._pending = False  # this one stops the run: nothing more to deliver
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in EXIT_CODES:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False

    def check(self):
        """Raise KeyboardInterrupt if a signal came since the last check."""
        if self._pending and not self._depth:
            self._pending = False
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def critical(self):
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if not self._depth and self._pending and self.count > 1:
                self._pending = False
                raise KeyboardInterrupt

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.signum, 130)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "SIGINT"
