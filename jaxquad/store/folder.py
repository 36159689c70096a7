"""The output folder of a study (sweep, tune, compare, falsify, realism) and the rules by which
jaxquad touches it: one discipline for every command that writes a folder.

Every study's ``OUT`` holds::

    OUT/.jaxquad.lock    advisory lock held for the duration of a run (:mod:`jaxquad.store.lock`)
    OUT/manifest.json    format marker, kind, the run's identity (sha256 of the spec's
                         content and of every input it reads, jaxquad's version), and the
                         sha256 of every file the run wrote ("files"; "pending": files
                         recorded before they were renamed into place)

The rules:

* jaxquad overwrites or deletes only a file it can prove it wrote: one the manifest lists
  (under "files" or "pending") with a matching sha256, its own temporary files
  (``NAME.tmp-PID`` of an output) and staging folders (``.jaxquad-staging-PID``, emptied file
  by file). Nothing is ever removed recursively; an unreadable manifest is moved aside under
  ``--force``, never deleted.
* A file is recorded (with its sha256, as pending) in the manifest before it can appear under
  its final name (:meth:`StudyFolder.commit`, :meth:`StudyFolder.staged`), so a run killed at
  any point leaves an OUT that ``--resume`` continues and ``--force`` starts over.
* Every check runs under the lock before anything is computed; every file that blocks the run
  is named in one error, with one ``mv`` line that moves them aside.
* The same flags everywhere. None: a fresh OUT (or one holding this run's identity and no
  work yet). ``resume``: continue the run of the same identity; files that verify are kept
  (a finished phase is not computed again), a different identity is refused. ``force``:
  start over, removing only what jaxquad wrote, writing beside files it did not write.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys

from jaxquad.store.io import (
    StoreError,
    atomic_write,
    io_error,
    remove_quietly,
    sha256_file,
    write_json,
)
from jaxquad.store.lock import LOCK, Lock
from jaxquad.store.manifest import (
    FORMAT,
    MANIFEST,
    MATCH,
    PYTHON,
    STAGING,
    STAGING_RE,
    TEMPORARY_RE,
    Naming,
    aside_name,
    blocked_error,
)


class StudyFolder:
    """One study's output folder: lock, manifest, attribution, atomic recorded writes.

    Args:
        out: the folder. kind: ``"tune"``, ``"compare"``, ... (in the manifest).
        identity: what made the run: ``spec`` (name), ``spec_sha256`` (content and inputs),
            ``jaxquad`` (version), and anything informative; a resume must match :data:`MATCH`.
        naming: how errors name the folder and flags (:data:`CLI` or :data:`PYTHON`).
        folders: sub-folders the study writes (other study folders, parts): jaxquad's own.
    """

    format = FORMAT
    word = "files"  # what this study's work is called in the errors

    def __init__(
        self, out: str, kind: str, identity: dict, naming: Naming = PYTHON, folders=()
    ) -> None:
        self.out, self.kind, self.identity, self.naming = out, kind, identity, naming
        self.folders = tuple(folders)
        self.lock = Lock(out, naming.out)
        self.files: dict[str, str] = {}  # name -> sha256 of what this folder's runs wrote
        self.pending: dict[str, str] = {}  # recorded, about to be renamed into place
        self.outputs: list[str] = []

    def path(self, name: str) -> str:
        """Path of ``name`` in OUT."""
        return os.path.join(self.out, name)

    # ------------------------------------------------------------------ hooks
    def manifest(self) -> dict:
        """The manifest's content."""
        out = {"format": self.format, "kind": self.kind, "identity": self.identity}
        # sorted: a run and a resume of it (which lists the files it verified in name order)
        # write the same bytes
        out["files"] = dict(sorted(self.files.items()))
        if self.pending:
            out["pending"] = dict(sorted(self.pending.items()))
        return out

    def old_identity(self, old: dict) -> dict:
        """The identity a manifest read from OUT records."""
        ident = old.get("identity")
        return ident if isinstance(ident, dict) else {}

    def matches(self, old: dict) -> bool:
        """Whether the manifest ``old`` records a run of this identity."""
        ident = self.old_identity(old)
        return old.get("kind") == self.kind and all(
            ident.get(k) == self.identity.get(k) for k in MATCH
        )

    def setup(self) -> None:
        """Create the sub-folders the checks need (after the manifest checks)."""

    def has_work(self, listed: dict) -> bool:
        """Whether OUT holds this run's work (a plain run then asks for resume or force)."""
        return bool(listed)

    def recognise(self, name: str) -> bool:
        """Whether an unlisted output is proven jaxquad's by its content."""
        return False

    def extra_blockers(self) -> list[tuple[str, str]]:
        """Further (path, why) that block the run (a part file without a record, ...)."""
        return []

    def clear(self) -> None:
        """Remove the study's own work besides the listed files (when starting over)."""

    def is_temporary(self, name: str) -> bool:
        """Whether ``name`` in OUT is jaxquad's temporary file of this study."""
        m = TEMPORARY_RE.match(name)
        return bool(m) and m.group(1) in (*self.outputs, MANIFEST)

    def temporary_folders(self) -> list[tuple[str, object]]:
        """(folder, predicate on a name) of every folder with temporaries to clean."""
        return [(self.out, self.is_temporary)]

    # ------------------------------------------------------------------ manifest
    def write_manifest(self) -> None:
        """Write the manifest atomically."""
        write_json(self.path(MANIFEST), self.manifest())

    def read_manifest(self, force: bool = False) -> dict | None:
        """The manifest if jaxquad wrote it; None if there is none; refuses a foreign one. An
        unreadable one is refused, or under ``force`` renamed aside (never deleted)."""
        n, path = self.naming, self.path(MANIFEST)
        if not os.path.exists(path):
            return None
        try:
            with open(path) as fh:
                old = json.load(fh)
        except (OSError, ValueError) as exc:
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            if not force:
                raise StoreError(
                    n.out,
                    f"{path} is not a manifest jaxquad can read ({why}); jaxquad will not "
                    f"touch this folder: use another {n.out}, or {n.force} to set that file "
                    "aside (renamed, never deleted) and start over",
                ) from None
            aside = aside_name(path)
            try:
                os.rename(path, aside)
            except OSError as err:
                raise io_error(path, err) from None
            print(
                f"jaxquad: warning: {path} is not a manifest jaxquad can read ({why}); "
                f"moved it aside to {aside} (nothing deleted)",
                file=sys.stderr,
            )
            return None
        if not isinstance(old, dict) or old.get("format") != self.format:
            fmt = old.get("format") if isinstance(old, dict) else None
            other = (
                f"belongs to another kind of jaxquad folder ({fmt!r})"
                if isinstance(fmt, str) and fmt.startswith("jaxquad-")
                else f"was not written by this version of jaxquad (no format marker "
                f"{self.format!r})"
            )
            raise StoreError(
                n.out,
                f"{path} {other}; jaxquad will not touch this folder: use another {n.out}, "
                "or move the folder's files away",
            )
        return old

    # ------------------------------------------------------------------ preparing OUT
    def prepare(self, resume: bool, force: bool, outputs: list[str]) -> bool:
        """Create or check OUT for this run, under the lock, before anything is computed.

        Every check runs before anything is deleted: a refusal leaves OUT as it was (and
        releases the lock).

        Args:
            resume: keep the verified files of the same run. force: start over in an OUT
                holding another run (only files jaxquad wrote are removed).
            outputs: names (in OUT) of the files the run will write.

        Returns:
            Whether every output is already there and verified (a finished run, resumed).
        """
        n = self.naming
        self.outputs = list(outputs)
        if os.path.exists(self.out) and not os.path.isdir(self.out):
            raise StoreError(n.out, f"{self.out} exists and is not a folder")
        try:
            os.makedirs(self.out, exist_ok=True)
        except OSError as exc:
            raise io_error(self.out, exc) from None
        self.lock.acquire()
        try:
            self._prepare(resume, force)
        except BaseException:
            self.lock.release()
            raise
        return resume and all(name in self.files for name in self.outputs)

    def _prepare(self, resume: bool, force: bool) -> None:
        n = self.naming
        old = self.read_manifest(force)
        same = old is not None and self.matches(old)
        self._check_manifest(old, same, resume, force)
        self.setup()
        self.remove_temporaries()
        listed, changed = self._verified(old)
        if same and not resume and not force and self.has_work(listed):
            raise StoreError(
                n.out,
                f"{self.out} already holds {self.word} of this spec; use {n.resume} to "
                f"continue it or {n.force} to start over",
            )
        blockers = [(p, "changed since jaxquad wrote it") for p in changed]
        for name in self.outputs:
            if name in listed or not os.path.exists(self.path(name)):
                continue
            if self.recognise(name):
                listed[name] = sha256_file(self.path(name))
            else:
                blockers.append((self.path(name), "no manifest lists it"))
        blockers += self.extra_blockers()
        if blockers:
            raise blocked_error(self.out, self.naming, blockers)
        if resume:
            self.files = listed
        else:  # start over: remove what this folder's runs wrote
            for name in listed:
                remove_quietly(self.path(name))
            self.clear()
            self.files = {}
        self.pending = {}
        self.write_manifest()

    def _check_manifest(self, old: dict | None, same: bool, resume: bool, force: bool) -> None:
        """Refuse an OUT this run may not take over: foreign files (no manifest) unless forced
        or resumed, another run on resume, another spec unless forced."""
        n = self.naming
        if old is None:
            foreign = [e for e in self._entries() if e not in (LOCK, *self.folders)]
            foreign = [e for e in foreign if not (self.is_temporary(e) or STAGING_RE.match(e))]
            if foreign and not force and not resume:
                raise StoreError(
                    n.out,
                    f"{self.out} exists and is not a jaxquad {self.kind} folder (it holds "
                    f"{foreign[0]!r}); use another {n.out}, or {n.force} to write beside "
                    "those files (jaxquad never deletes them)",
                )
            return
        ident = self.old_identity(old)
        if resume and not same:
            version = f", jaxquad {ident['jaxquad']}" if "jaxquad" in ident else ""
            raise StoreError(
                n.resume,
                f"{self.out} holds a run of a different spec or input "
                f"({ident.get('spec')!r}, sha256 {str(ident.get('spec_sha256'))[:12]}"
                f"{version}); refusing to mix results: use another {n.out}, or {n.force} "
                "to start over",
            )
        if not same and not force:
            raise StoreError(
                n.out,
                f"{self.out} holds results of another spec ({ident.get('spec')!r}) or "
                f"of changed inputs; use {n.force} to replace them or {n.out} to choose "
                "another folder",
            )

    def _entries(self) -> list[str]:
        return sorted(os.listdir(self.out))

    def _verified(self, old: dict | None) -> tuple[dict, list[str]]:
        """({name: sha256} of the files the old manifest lists that exist unchanged, [paths
        of listed files that were changed])."""
        if not old:
            return {}, []
        files = old.get("files") if isinstance(old.get("files"), dict) else {}
        pending = old.get("pending") if isinstance(old.get("pending"), dict) else {}
        listed, changed = {}, []
        for name in sorted(set(files) | set(pending)):
            if os.path.basename(name) != name or name in (MANIFEST, LOCK):
                continue  # only plain names in OUT; never the manifest or the lock
            path = self.path(name)
            if not os.path.isfile(path):
                continue
            sha = sha256_file(path)
            if sha in (files.get(name), pending.get(name)):
                listed[name] = sha
            else:
                changed.append(path)
        return listed, changed

    def remove_temporaries(self) -> None:
        """Delete jaxquad's temporary files and staging folders left by a killed or failed
        run (safe under the lock: no other jaxquad process writes here)."""
        for folder, is_temporary in self.temporary_folders():
            if not os.path.isdir(folder):
                continue
            for name in os.listdir(folder):
                if is_temporary(name):
                    remove_quietly(os.path.join(folder, name))
        for name in os.listdir(self.out):
            if STAGING_RE.match(name):
                _empty_staging(self.path(name))

    # ------------------------------------------------------------------ writing
    def _check_writable(self, name: str) -> None:
        """Refuse to write ``name`` over a file this folder's manifest does not list."""
        if os.path.exists(self.path(name)) and name not in self.files and name not in self.pending:
            raise blocked_error(self.out, self.naming, [(self.path(name), "no manifest lists it")])

    def commit(self, name: str, write):
        """Write ``OUT/name``: ``write(tmp)`` to a temporary name, its sha256 recorded in the
        manifest, then the rename. Returns what ``write`` returns."""
        self._check_writable(name)

        def record(tmp):
            self.pending[name] = sha256_file(tmp)
            self.write_manifest()

        value = atomic_write(self.path(name), write, before_rename=record)
        self.files[name] = self.pending.pop(name)
        return value

    @contextlib.contextmanager
    def staged(self):
        """A staging folder in OUT for writers that write several files (figures); on exit
        every file in it is recorded in the manifest, then renamed into OUT."""
        stage = self.path(f"{STAGING}{os.getpid()}")
        try:
            os.makedirs(stage, exist_ok=True)
        except OSError as exc:
            raise io_error(stage, exc) from None
        try:
            try:
                yield stage
            except OSError as exc:  # a writer's disk full, read-only, ...: name the file
                raise io_error(exc.filename or os.path.join(self.out, "(report)"), exc) from None
            names = sorted(n for n in os.listdir(stage) if os.path.isfile(os.path.join(stage, n)))
            for name in names:
                self._check_writable(name)
            try:
                for name in names:
                    self.pending[name] = sha256_file(os.path.join(stage, name))
                self.write_manifest()
                for name in names:
                    os.replace(os.path.join(stage, name), self.path(name))
                    self.files[name] = self.pending.pop(name)
            except OSError as exc:
                raise io_error(self.out, exc) from None
        finally:
            _empty_staging(stage)

    @contextlib.contextmanager
    def running(self, resume: bool, force: bool, outputs: list[str]):
        """One run in this folder: :meth:`prepare` (under the lock), the body, :meth:`finish`
        when the body completes; the lock released however it ends."""
        try:
            self.prepare(resume, force, outputs)
            yield self
            self.finish()
        finally:
            self.release()

    def finish(self) -> None:
        """Record the files this run wrote (nothing pending) in the manifest."""
        self.pending = {}
        self.write_manifest()

    def release(self) -> None:
        """Release the lock."""
        self.lock.release()


def _empty_staging(stage: str) -> None:
    """Remove the plain files of a staging folder, then the folder if it is empty."""
    with contextlib.suppress(OSError):
        for name in os.listdir(stage):
            if os.path.isfile(os.path.join(stage, name)):
                remove_quietly(os.path.join(stage, name))
        os.rmdir(stage)
