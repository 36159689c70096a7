"""The progress line of a sweep: variants done, variants per second and ETA on stderr."""

from __future__ import annotations

import sys
import time


class Progress:
    """Variants done, variants per second and ETA on stderr (one line, redrawn)."""

    def __init__(self, total: int, done: int = 0, enabled: bool = True):
        self.total, self.done, self.enabled = total, done, enabled
        self.start, self.start_done, self.last = time.time(), done, 0.0
        self.tty = sys.stderr.isatty()

    def advance(self, n: int) -> None:
        """Count ``n`` more variants done; redraw the line on a tty, elsewhere print it at most
        every 5 s and at the end."""
        self.done += n
        now = time.time()
        if not self.enabled or (not self.tty and now - self.last < 5 and self.done < self.total):
            return
        self.show()

    def show(self) -> None:
        """Draw the line now (the variants whose parts are written)."""
        if not self.enabled:
            return
        now = self.last = time.time()
        rate = (self.done - self.start_done) / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * self.done / self.total)
        line = (
            f"[{bar:<30}] {self.done}/{self.total} variants  {rate:,.0f} variants/s  "
            f"ETA {eta:,.0f} s"
        )
        print(
            ("\r" if self.tty else "") + line,
            end="" if self.tty else "\n",
            file=sys.stderr,
            flush=True,
        )
        if self.tty and self.done >= self.total:
            print(file=sys.stderr)
