"""File primitives of the output folder: the error it raises, checksums, and writes that
are atomic (a temporary name beside the target, then a rename), so that a killed run never
leaves a half-written file under a name jaxquad trusts."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os

import pandas as pd

from jaxquad.errors import ConfigError


class StoreError(ConfigError):
    """The output folder cannot be used safely (foreign files, a lock, a file system error)."""


def io_error(path: str, exc: OSError) -> StoreError:
    """One-line error naming the path and the cause (``Read-only file system``, ...)."""
    return StoreError(path, f"cannot write: {exc.strerror or exc}")


def sha256_file(path: str) -> str:
    """Hex sha256 of the file at ``path`` (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def atomic_write(path: str, write, before_rename=None):
    """``write(tmp)`` to a temporary name beside ``path``, then (after
    ``before_rename(tmp)``, if given: e.g. recording its checksum) rename it into place; the
    temporary file is removed on any failure. Returns what ``write`` returns."""
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        value = write(tmp)
        if before_rename is not None:
            before_rename(tmp)
        os.replace(tmp, path)
        return value
    except OSError as exc:
        remove_quietly(tmp)
        raise io_error(path, exc) from None
    except BaseException:
        remove_quietly(tmp)
        raise


def remove_quietly(path: str) -> None:
    """Remove a file; one that is already gone or cannot be removed is left as it is."""
    with contextlib.suppress(OSError):
        os.remove(path)


def _write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` (not atomic: :func:`write_json` wraps it)."""
    with open(path, "wb") as fh:
        fh.write(data)


def write_json(path: str, obj: dict) -> None:
    """Write JSON atomically (temporary name, then rename)."""
    atomic_write(path, lambda tmp: _write_bytes(tmp, json.dumps(obj, indent=1).encode()))


def write_parquet(df: pd.DataFrame, path: str) -> str:
    """Write a table atomically and return the sha256 of the file written."""

    def write(tmp):
        df.to_parquet(tmp, index=False)
        return sha256_file(tmp)

    return atomic_write(path, write)
