"""The progress display of a sweep: points done, failures, time left, in plain text.

On a terminal one line is redrawn in place (``\\r``); into a file or a pipe a line is
printed at most every ``interval_s`` seconds (and at the end), so that logs stay short.
The time left is the time per point of this run (wall clock over the points finished in
it, so it includes the parallelism) times the points left.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


def clock_text(seconds: float) -> str:
    """``75.3`` -> ``"1:15"``, ``3725`` -> ``"1:02:05"``; ``"?"`` when unknown."""
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Counts finished points and prints the line.

    Parameters
    ----------
    total : int
        Points of the sweep.
    already : int
        Points finished before this run (resume); counted as done, not in the rate.
    label : str
        What the line starts with (``"sweep duration"``).
    stream : text file, default ``sys.stderr``
    interval_s : float, s
        Least time between two lines when the stream is not a terminal.
    """

    def __init__(
        self,
        total: int,
        already: int = 0,
        label: str = "sweep",
        stream: TextIO | None = None,
        interval_s: float = 10.0,
    ) -> None:
        self.total = total
        self.already = already
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = interval_s
        self.done = 0
        self.failed = 0
        self.start = time.perf_counter()
        self._last = -math.inf
        self._width = 0
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False

    @property
    def left_s(self) -> float:
        """Estimated seconds until the last point is done."""
        if self.done == 0:
            return math.nan
        per_point = (time.perf_counter() - self.start) / self.done
        return per_point * (self.total - self.already - self.done)

    def line(self) -> str:
        finished = self.already + self.done
        elapsed = time.perf_counter() - self.start
        text = f"{self.label}: {finished}/{self.total} points done, {self.failed} failed, "
        text += f"{clock_text(elapsed)} elapsed"
        if finished < self.total:
            text += f", ~{clock_text(self.left_s)} left"
        return text

    def count(self, failed: bool = False) -> None:
        """One more point finished (``failed``: its status is not ``converged``)."""
        self.done += 1
        self.failed += int(failed)

    def update(self, failed: bool = False) -> None:
        """:meth:`count` the point and show the line."""
        self.count(failed)
        self.show(final=self.already + self.done >= self.total)

    def show(self, final: bool = False) -> None:
        now = time.perf_counter()
        if not (self.tty or final or now - self._last >= self.interval_s):
            return
        self._last = now
        text = self.line()
        if self.tty:
            pad = max(0, self._width - len(text))
            self._width = len(text)
            self.stream.write("\r" + text + " " * pad + ("\n" if final else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the line on a terminal if the sweep stopped early."""
        if self.tty and self._width and self.already + self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()
