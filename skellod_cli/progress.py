"""Progress of long work, reported by the core and shown (or not) by the caller.

The core knows nothing of terminals: a long operation takes a `Progress` and calls `task`,
`advance` and `done` on it. `SILENT` does nothing and is every operation's default; the command
line passes `StderrProgress` only when stderr is a terminal and neither `--quiet` nor `--json`
was given, so piped and machine-readable runs stay silent.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Does nothing. Subclasses show it; the core only calls these three methods."""

    def task(self, label: str, total: int | None = None) -> None:
        """A new step of `total` units (None: unknown length) replaces the current one."""

    def advance(self, units: int = 1, detail: str | None = None) -> None:
        """`units` more are done; `detail` names what is being worked on now (a file, a clip)."""

    def done(self) -> None:
        """The current step is finished."""


SILENT = Progress()


class StderrProgress(Progress):
    """One self-rewriting line on a terminal: label, bar, count, elapsed time and ETA."""

    WIDTH = 24
    INTERVAL = 0.1  # seconds between redraws: a fast loop must not be slowed by the terminal

    def __init__(self, stream: TextIO | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.label, self.total, self.count, self.detail = "", None, 0, ""
        self.started = self.drawn = 0.0
        self.shown = False

    def task(self, label: str, total: int | None = None) -> None:
        self.done()
        self.label, self.total, self.count, self.detail = label, total, 0, ""
        self.started = time.monotonic()
        self._draw(force=True)

    def advance(self, units: int = 1, detail: str | None = None) -> None:
        self.count += units
        renamed = detail is not None and detail != self.detail
        if renamed:
            self.detail = detail
        self._draw(force=renamed and not units)  # a new name alone is shown at once

    def done(self) -> None:
        if self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.shown = False

    def _draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.drawn < self.INTERVAL:
            return
        self.drawn = now
        elapsed = now - self.started
        parts = [self.label]
        if self.total:
            filled = min(self.WIDTH, self.WIDTH * self.count // self.total)
            parts.append("[" + "#" * filled + "-" * (self.WIDTH - filled) + "]")
            parts.append(f"{self.count}/{self.total}")
            if 0 < self.count < self.total:
                parts.append(f"ETA {_clock(elapsed * (self.total - self.count) / self.count)}")
        elif self.count:
            parts.append(str(self.count))
        parts.append(_clock(elapsed))
        if self.detail:
            parts.append(self.detail)
        self.stream.write("\r\x1b[K" + "  ".join(parts))
        self.stream.flush()
        self.shown = True


def _clock(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 60}:{seconds % 60:02d}"
