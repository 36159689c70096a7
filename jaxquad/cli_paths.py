"""The command line's checks of output paths, before anything runs: a file (``--plot``,
``--trajectory``, ``stability-table --out``) or a folder (every study's ``--out``)."""

from __future__ import annotations

from jaxquad.errors import ConfigError


def check_output_file(path: str, flag: str) -> None:
    """Refuse an output file that cannot be written, before anything runs: an empty name, a
    folder, a missing or read-only parent folder."""
    import os

    if not path:
        raise ConfigError(flag, "empty file name")
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ConfigError(flag, f"{path} is a folder, not a file")
    if not os.path.isdir(parent):
        raise ConfigError(flag, f"{path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise ConfigError(flag, f"{path}: not writable")


def check_output_folder(path: str, flag: str = "--out") -> None:
    """Refuse an output folder that is a file, or whose nearest existing parent is not a
    writable folder, before anything runs."""
    import os

    if not path:
        raise ConfigError(flag, "empty folder name")
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(flag, f"{path} exists and is not a folder")
    parent = os.path.abspath(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        raise ConfigError(flag, f"{path}: cannot create it under {parent} (not a writable folder)")


def check_out_flag(args) -> None:
    """Refuse ``--out ''`` on every command that takes --out: an empty name is a mistake
    (a script's unset variable), not a request for the default."""
    if getattr(args, "out", None) == "":
        kind = "file" if args.command == "stability-table" else "folder"
        raise ConfigError("--out", f"empty {kind} name")
