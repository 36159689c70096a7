"""SIGINT and SIGTERM: stop a run within seconds wherever they arrive, never swallowed.

:func:`install` (the command line calls it first) makes both signals raise
:class:`KeyboardInterrupt` in the main thread, as Python's own SIGINT handler does, and
records which signal came. Python runs a handler only between bytecodes, so a signal that
arrives while the main thread waits in compiled code (an XLA compile, a scan) takes effect
when that code returns; long rollouts therefore run in segments of bounded time
(:func:`jaxquad.sim.batch.segment_length`), with :func:`check` between them.

:func:`check` raises again when a signal was recorded: a :class:`KeyboardInterrupt` raised
inside a finaliser or a callback is printed as "Exception ignored" and dropped by Python, and
the run would go on; the next check stops it (and the dropped exception is not printed).

A watchdog thread, woken through :func:`signal.set_wakeup_fd` even while the main thread is
inside compiled code, ends the process after :data:`GRACE_S` seconds if the main thread has
not: status :data:`EXIT_INTERRUPTED`, the message of :func:`on_interrupt` on stderr. What is on
disk then is what a kill leaves, which a sweep resumes (``--resume``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

#: Exit status of an interrupted command, for SIGINT and SIGTERM alike (128 + SIGINT: what
#: a shell reports for Ctrl-C; the sweep's resume line tells the two apart from a failure).
EXIT_INTERRUPTED = 130
#: Seconds the main thread has to stop by itself before the watchdog ends the process.
GRACE_S = 5.0

_lock = threading.Lock()
_state: dict = {"signal": None, "message": "jaxquad: interrupted", "reported": False}


def _handler(signum, frame):
    with _lock:
        if _state["signal"] is None:
            _state["signal"] = signum
    raise KeyboardInterrupt


def install() -> None:
    """Handle SIGINT and SIGTERM as above (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread() or _state.get("installed"):
        return
    _state["installed"] = True
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    _state["unraisablehook"] = sys.unraisablehook
    sys.unraisablehook = _unraisable
    read, write = os.pipe()
    os.set_blocking(write, False)
    signal.set_wakeup_fd(write, warn_on_full_buffer=False)
    threading.Thread(target=_watch, args=(read,), name="jaxquad-interrupt", daemon=True).start()


def _unraisable(unraisable) -> None:
    # the handler ran inside a finaliser or a gc callback (jax has one), where Python
    # prints the exception and drops it: the signal is recorded, so check() or the watchdog
    # still stops the run; the printed traceback would only alarm
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _state["signal"] is not None:
        return
    _state["unraisablehook"](unraisable)


def received() -> int | None:
    """The signal that interrupted the run (its number), or None."""
    return _state["signal"]


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if a signal was received (see the module doc)."""
    if _state["signal"] is not None:
        raise KeyboardInterrupt


def on_interrupt(message: str) -> None:
    """The line the watchdog prints if it has to end the process (e.g. the resume command)."""
    _state["message"] = message


def report(message: str | None = None) -> int:
    """Print ``message`` (default: the :func:`on_interrupt` line) on stderr once, mark the
    interruption handled and return :data:`EXIT_INTERRUPTED`. Further signals are ignored
    from here on: the process is about to exit, and a second Ctrl-C must not turn that
    into a traceback."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass
    with _lock:
        first = not _state["reported"]
        _state["reported"] = True
    if first:
        try:
            print(f"\n{message or _state['message']}", file=sys.stderr, flush=True)
        except (OSError, ValueError):  # stderr closed
            pass
    return EXIT_INTERRUPTED


def _watch(fd: int) -> None:
    wanted = {int(signal.SIGINT), int(signal.SIGTERM)}
    while True:
        try:
            data = os.read(fd, 64)
        except OSError:
            return
        if not data:
            return
        if wanted & set(data):
            break
    time.sleep(GRACE_S)
    # still alive: the main thread is stuck in compiled code (or in a slow exit)
    with _lock:
        first = not _state["reported"]
        _state["reported"] = True
    if first:
        try:
            os.write(2, f"\n{_state['message']}\n".encode())
        except OSError:
            pass
    os._exit(EXIT_INTERRUPTED)
