"""The advisory lock on a study's output folder: one jaxquad run at a time per OUT."""

from __future__ import annotations

import json
import os
import socket
import sys
import time

from jaxquad.store.io import StoreError, io_error

LOCK = ".jaxquad.lock"


class Lock:
    """Exclusive advisory lock on OUT (``fcntl.flock`` on ``OUT/.jaxquad.lock``).

    The kernel releases it on any exit, SIGKILL included, so a killed run never blocks the
    next one. Where the file system does not support ``flock``, the pid and host written in
    the file decide: a live holder refuses, a dead one on this host is reported as stale.
    """

    def __init__(self, out: str, field: str = "--out"):
        self.path = os.path.join(out, LOCK)
        self.field = field  # how errors name the folder (``--out``, ``out``)
        self.fh = None

    def _holder(self) -> dict:
        """What the lock file says about its holder (pid, host, started, command); {} if
        unreadable."""
        try:
            with open(self.path) as fh:
                return json.load(fh)
        except (OSError, ValueError):
            return {}

    def acquire(self) -> None:
        """Take the lock and record this process in it; refuse if another run holds it."""
        import fcntl

        try:
            fh = open(self.path, "a+")  # noqa: SIM115 (held open: the flock lives with it)
        except OSError as exc:
            raise io_error(self.path, exc) from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            h = self._holder()
            raise StoreError(
                self.field,
                f"{os.path.dirname(self.path)} is in use by another jaxquad "
                f"run (pid {h.get('pid', '?')} on {h.get('host', '?')} since "
                f"{h.get('started', '?')}); wait for it to finish or stop it, "
                f"or use another {self.field}",
            ) from None
        except OSError:  # no flock here: fall back on the recorded pid
            self._check_recorded_holder()
        self.fh = fh
        fh.seek(0)
        fh.truncate()
        fh.write(
            json.dumps(
                {
                    "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                    "command": " ".join(sys.argv),
                }
            )
        )
        fh.flush()

    def _check_recorded_holder(self) -> None:
        """Without ``flock``: refuse if the recorded holder is another live process, on another
        host, or a dead process (a stale lock)."""
        h = self._holder()
        if not h or h.get("pid") == os.getpid():
            return
        if h.get("host") != socket.gethostname():
            raise StoreError(
                self.field,
                f"{self.path} names a run on host {h.get('host')} (pid "
                f"{h.get('pid')}); if it has ended, delete that file",
            )
        try:
            os.kill(int(h["pid"]), 0)
        except (ProcessLookupError, ValueError, KeyError):
            raise StoreError(
                self.field,
                f"stale lock {self.path} left by pid {h.get('pid')} (no longer "
                "running); if no jaxquad run uses this folder, delete that "
                "file",
            ) from None
        except PermissionError:
            pass
        raise StoreError(
            self.field,
            f"{os.path.dirname(self.path)} is in use by pid {h['pid']}; wait "
            f"for it to finish or use another {self.field}",
        )

    def release(self) -> None:
        """Release the lock (if held)."""
        if self.fh is not None:
            self.fh.close()  # closing the descriptor releases the flock
            self.fh = None
