"""The progress line of a study: work done, its rate and the ETA on stderr (a sweep's
variants, a tuning's iterations)."""

from __future__ import annotations

import sys
import time


class Progress:
    """Units done, units per second and ETA on stderr (one line, redrawn on a terminal;
    elsewhere printed at most every 5 s and at the end). ``unit``: what is counted
    (``"variants"``, ``"iterations"``)."""

    def __init__(self, total: int, done: int = 0, enabled: bool = True, unit: str = "variants"):
        self.total, self.done, self.enabled, self.unit = total, done, enabled, unit
        self.start, self.start_done, self.last = time.time(), done, 0.0
        self.tty = sys.stderr.isatty()
        self.drawn = False  # a terminal line without its newline yet

    def advance(self, n: int) -> None:
        """Count ``n`` more units done; redraw the line on a tty, elsewhere print it at most
        every 5 s and at the end."""
        self.done += n
        now = time.time()
        if not self.enabled or (not self.tty and now - self.last < 5 and self.done < self.total):
            return
        self.show()

    def show(self) -> None:
        """Draw the line now (the units done)."""
        if not self.enabled:
            return
        now = self.last = time.time()
        rate = (self.done - self.start_done) / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * min(self.done, self.total) / max(self.total, 1))
        shown = f"{rate:,.0f}" if rate >= 10 or self.unit == "variants" else f"{rate:.2g}"
        line = (
            f"[{bar:<30}] {self.done}/{self.total} {self.unit}  {shown} {self.unit}/s  "
            f"ETA {eta:,.0f} s"
        )
        print(
            ("\r" if self.tty else "") + line,
            end="" if self.tty else "\n",
            file=sys.stderr,
            flush=True,
        )
        self.drawn = self.tty
        if self.tty and self.done >= self.total:
            self.close()

    def note(self, line: str, say=print) -> None:
        """``say(line)`` (a message on stdout) without breaking the line: on a terminal the
        line is cleared first and redrawn after."""
        if self.drawn:
            print("\r\x1b[K", end="", file=sys.stderr, flush=True)
            self.drawn = False
            say(line)
            self.show()
        else:
            say(line)

    def close(self) -> None:
        """End a terminal line (a run that stopped before its total, or finished)."""
        if self.drawn:
            print(file=sys.stderr, flush=True)
            self.drawn = False
