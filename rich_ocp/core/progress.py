"""A small progress reporter for long loops (no dependency).

On a TTY it draws a one-line bar with rate and ETA; otherwise (Snakemake logs, CI) it
writes a plain log line about every 10 % or every 10 s, whichever comes first.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import TextIO

__all__ = ["Progress"]


def _fmt_time(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Report progress of `total` units of work.

    ``with Progress(len(items), "IK") as p: ... p.update()``. By default it reports only when
    the `rich_ocp` logger is enabled for INFO (so `rich-ocp --quiet` silences it);
    `enabled=True/False` forces it. With `delay` [s], nothing is reported before that much
    time has passed (work that ends sooner prints nothing). `clock` is injectable for tests.
    """

    bar_width = 24

    def __init__(
        self,
        total: int,
        desc: str = "",
        stream: TextIO | None = None,
        *,
        enabled: bool | None = None,
        tty: bool | None = None,
        clock=time.monotonic,
        min_interval: float = 0.1,
        log_interval: float = 10.0,
        delay: float = 0.0,
    ):
        self.total = max(int(total), 0)
        self.desc = desc
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            enabled = logging.getLogger("rich_ocp").isEnabledFor(logging.INFO)
        self.enabled = enabled
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty and isatty())
        self.tty = tty
        self.clock = clock
        self.min_interval = min_interval
        self.log_interval = log_interval
        self.delay = delay
        self._shown = False
        self.n = 0
        self._t0 = clock()
        self._last_draw = -float("inf")
        self._last_log_t = self._t0
        self._last_log_frac = 0.0
        self._closed = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        self.n += n
        if not self.enabled:
            return
        now = self.clock()
        if not self._shown:
            if now - self._t0 < self.delay:
                return
            if self.delay > 0 and not self.tty:
                self._log(now)  # the first line once the delay has passed
                return
        if self.tty:
            if now - self._last_draw >= self.min_interval or self.n >= self.total:
                self._draw(now)
        else:
            frac = self.n / self.total if self.total else 1.0
            if frac - self._last_log_frac >= 0.1 or now - self._last_log_t >= self.log_interval:
                self._log(now)

    def _stats(self, now: float) -> tuple[float, float, float]:
        elapsed = max(now - self._t0, 1e-9)
        rate = self.n / elapsed
        remaining = (self.total - self.n) / rate if rate > 0 else float("inf")
        return elapsed, rate, max(remaining, 0.0)

    def _line(self, now: float) -> str:
        elapsed, rate, eta = self._stats(now)
        pct = 100.0 * self.n / self.total if self.total else 100.0
        return f"{self.desc}: {self.n}/{self.total} ({pct:.0f}%) {rate:.3g}/s elapsed {_fmt_time(elapsed)} ETA {_fmt_time(eta)}"

    def _draw(self, now: float) -> None:
        elapsed, rate, eta = self._stats(now)
        frac = min(self.n / self.total, 1.0) if self.total else 1.0
        full = int(frac * self.bar_width)
        bar = "#" * full + "-" * (self.bar_width - full)
        self.stream.write(
            f"\r{self.desc} |{bar}| {self.n}/{self.total} {100 * frac:3.0f}% "
            f"[{rate:.3g}/s, ETA {_fmt_time(eta)}]\x1b[K"
        )
        self.stream.flush()
        self._last_draw = now
        self._shown = True

    def _log(self, now: float) -> None:
        self.stream.write(self._line(now) + "\n")
        self.stream.flush()
        self._last_log_t = now
        self._last_log_frac = self.n / self.total if self.total else 1.0
        self._shown = True

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if not self.enabled:
            return
        now = self.clock()
        if not self._shown and now - self._t0 < self.delay:
            return  # over before the delay: nothing was shown, nothing to close
        if self.tty:
            self._draw(now)
            self.stream.write("\n")
            self.stream.flush()
        elif self._last_log_frac < 1.0 or self.n != self.total:
            self._log(now)
