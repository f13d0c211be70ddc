"""A one-line progress bar on stderr (only when stderr is a terminal, else a few lines)."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, label: str, stream=None) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last_decile = -1

    def __call__(self, fraction: float) -> None:
        elapsed = time.perf_counter() - self.t0
        if self.tty:
            n = int(30 * fraction)
            self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] "
                              f"{100 * fraction:5.1f}%  {elapsed:5.1f} s")
            self.stream.flush()
        elif int(10 * fraction) > self._last_decile:
            self._last_decile = int(10 * fraction)
            self.stream.write(f"{self.label}: {100 * fraction:.0f}% ({elapsed:.1f} s)\n")

    def done(self, note: str = "") -> None:
        elapsed = time.perf_counter() - self.t0
        end = "\r" if self.tty else ""
        self.stream.write(f"{end}{self.label}: done in {elapsed:.1f} s {note}".rstrip() + "\n")
        self.stream.flush()
