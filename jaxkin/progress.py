"""Progress bars on stderr for long work (internal: used by `jaxkin.workspace` and the CLI).

`progress_bar` returns tqdm's bar when tqdm is installed (the ``progress`` extra) and a small
built-in text bar otherwise, so long work is never silent for want of an optional package.
Both have ``update(n)``, ``set_description(text)`` and ``close()`` and work as context
managers; a disabled bar does nothing. The built-in bar redraws one line in place on a
terminal and, elsewhere (a log file, CI), writes a plain line at every tenth of the work.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

__all__ = ["progress_bar"]


class _NoBar:
    """The bar of disabled progress: accepts every call, prints nothing."""

    def update(self, n: int = 1) -> None:
        pass

    def set_description(self, desc: str) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _TextBar(_NoBar):
    """``desc:  40% |########            | 4/10 chunks [3.1 s, ~4.6 s left]`` on stderr."""

    width = 24

    def __init__(self, total: int, desc: str, unit: str, file: IO[str], min_interval: float):
        self.total, self.desc, self.unit, self.file = max(int(total), 1), desc, unit, file
        self.n, self.t0, self.min_interval = 0, time.perf_counter(), min_interval
        self.tty = bool(getattr(file, "isatty", lambda: False)())
        self.last_draw, self.last_tenth, self.closed = -1.0, -1, False
        self._draw(force=True)

    def _line(self) -> str:
        frac = min(self.n / self.total, 1.0)
        filled = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.t0
        left = f", ~{elapsed * (1 - frac) / frac:.1f} s left" if 0 < frac < 1 else ""
        return (f"{self.desc}: {100 * frac:3.0f}% |{'#' * filled}{' ' * (self.width - filled)}| "
                f"{self.n:,}/{self.total:,} {self.unit} [{elapsed:.1f} s{left}]")

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if self.tty:
            if force or now - self.last_draw >= self.min_interval:
                self.file.write("\r" + self._line() + "\x1b[K")
                self.file.flush()
                self.last_draw = now
            return
        tenth = int(10 * min(self.n / self.total, 1.0))
        if force or tenth > self.last_tenth:
            self.file.write(self._line() + "\n")
            self.file.flush()
            self.last_tenth = tenth

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        self._draw(force=self.n >= self.total)

    def set_description(self, desc: str) -> None:
        self.desc = desc
        self._draw(force=True)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.tty:  # leave the terminal line clean, as tqdm's leave=False does
            self.file.write("\r\x1b[K")
            self.file.flush()


def progress_bar(total: int, desc: str, *, unit: str = "it", enabled: bool = True,
                 file: IO[str] | None = None, min_interval: float = 0.1) -> Any:
    """A progress bar over `total` units of work, or a silent stand-in if not `enabled`.

    Args:
        total: units of work (samples, targets, steps).
        desc: what is being done, shown before the bar.
        unit: name of one unit.
        enabled: False gives a bar that prints nothing.
        file: stream to draw on (default ``sys.stderr``).
        min_interval: seconds between redraws on a terminal.
    Returns:
        A ``tqdm.tqdm`` if tqdm is importable, else the built-in bar; either has
        ``update(n)``, ``set_description(text)`` and ``close()``.
    """
    if not enabled:
        return _NoBar()
    file = sys.stderr if file is None else file
    try:
        from tqdm import tqdm
    except ImportError:
        return _TextBar(total, desc, unit, file, min_interval)
    return tqdm(total=total, desc=desc, unit=unit, unit_scale=total >= 10_000, leave=False,
                file=file, mininterval=min_interval, dynamic_ncols=True)
