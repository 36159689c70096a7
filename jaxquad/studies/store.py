"""The output folder of a sweep, and the rules by which jaxquad touches it.

Layout of ``OUT``::

    OUT/.jaxquad.lock              advisory lock held for the duration of a run (pid, host)
    OUT/manifest.json              format marker, spec identity, the plan of every part, and
                                   the sha256 of every file the run wrote
    OUT/parts/part-00000.parquet   one per chunk of the plan
    OUT/parts/part-00000.json      its record: variant range, row count, sha256 of the part
    OUT/results.parquet            the merged table, one row per variant
    OUT/summary.md, *.png, ...     the report

The rules: jaxquad deletes or overwrites only what it can prove it wrote: a file the
manifest lists with a matching sha256, a part whose record (``part-N.json``, written before
the part is renamed into place) carries jaxquad's format marker, and its own temporary files
(``NAME.tmp-PID``). Nothing is ever removed recursively. A file it cannot attribute, where it
needs to write, makes it refuse before anything is simulated. A part is merged only when its
record, its sha256 and its variant column all match the plan; the merged table must hold
exactly one row per variant before it replaces ``results.parquet``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re

import numpy as np
import pandas as pd

from jaxquad.studies.lock import LOCK, Lock
from jaxquad.studies.store_io import (
    StoreError,
    atomic_write,
    io_error,
    remove_quietly,
    sha256_file,
    write_json,
    write_parquet,
)

FORMAT = "jaxquad-sweep/2"
PART_FORMAT = "jaxquad-part/1"
MANIFEST = "manifest.json"
RESULTS = "results.parquet"
#: What a resume must match (the spec's name and path may differ: same content, same run).
IDENTITY = ("spec_sha256", "variants", "chunk", "chunks", "plan_sha256")
_TMP = re.compile(r"^(manifest\.json|results\.parquet|part-\d{5,}\.(parquet|json))\.tmp-\d+$")


def variants_digest(variants: np.ndarray) -> str:
    """sha256 of a part's variant indices (int64, in plan order)."""
    return hashlib.sha256(np.asarray(variants, np.int64).tobytes()).hexdigest()


def part_name(i: int) -> str:
    """File name of part ``i`` of the plan (``part-00003.parquet``)."""
    return f"part-{i:05d}.parquet"


class Store:
    """One sweep's output folder: manifest, parts, records, verification, safe clean-up.

    Args:
        out: the folder. identity: the run's description for the manifest (spec name and
            sha256, variants, chunk, chunks, seed, spec path); a resume must match its
            :data:`IDENTITY` keys. plan: the variant indices of every part (int arrays).
    """

    def __init__(self, out: str, identity: dict, plan: list[np.ndarray]):
        self.out, self.plan = out, plan
        digest = hashlib.sha256()
        for v in plan:
            digest.update(variants_digest(v).encode())
        self.identity = {**identity, "plan_sha256": digest.hexdigest()}
        self.parts = os.path.join(out, "parts")
        self.lock = Lock(out)

    # ------------------------------------------------------------------ paths
    def part(self, i: int) -> str:
        """Path of part i's table."""
        return os.path.join(self.parts, part_name(i))

    def record(self, i: int) -> str:
        """Path of part i's record (``part-NNNNN.json``)."""
        return os.path.join(self.parts, f"part-{i:05d}.json")

    # ------------------------------------------------------------------ manifest
    def read_manifest(self) -> dict | None:
        """The manifest if jaxquad wrote it; None if there is none; refuses a foreign one."""
        path = os.path.join(self.out, MANIFEST)
        if not os.path.exists(path):
            return None
        try:
            with open(path) as fh:
                old = json.load(fh)
        except (OSError, ValueError) as exc:
            raise StoreError(
                "--out",
                f"{path} is not a manifest jaxquad can read ({exc}); jaxquad "
                "will not touch this folder: use another --out",
            ) from None
        if not isinstance(old, dict) or old.get("format") != FORMAT:
            raise StoreError(
                "--out",
                f"{path} was not written by this version of jaxquad (no "
                f"format marker {FORMAT!r}); jaxquad will not touch this "
                "folder: use another --out, or move the folder's files away",
            )
        return old

    def write_manifest(self, files: dict | None = None, parts_sha: dict | None = None) -> None:
        """Write the manifest atomically: format, identity, the plan of every part (with its
        sha256 where ``parts_sha`` has it) and ``files`` (name -> sha256 of what the run wrote)."""
        parts_sha = parts_sha or {}
        parts = [
            {
                "file": f"parts/{part_name(i)}",
                "first": int(v.min()),
                "last": int(v.max()),
                "rows": len(v),
                "variants_sha256": variants_digest(v),
                "sha256": parts_sha.get(i),
            }
            for i, v in enumerate(self.plan)
        ]
        write_json(
            os.path.join(self.out, MANIFEST),
            {"format": FORMAT, **self.identity, "parts": parts, "files": files or {}},
        )

    # ------------------------------------------------------------------ parts
    def read_record(self, i: int) -> dict | None:
        """Part i's record if it is jaxquad's (any spec), else None."""
        try:
            with open(self.record(i)) as fh:
                rec = json.load(fh)
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) and rec.get("format") == PART_FORMAT else None

    def verify_part(self, i: int) -> str | None:
        """None if part i is exactly what this plan needs, else why not (one phrase)."""
        if not os.path.exists(self.part(i)):
            return "missing"
        rec = self.read_record(i)
        if rec is None:
            return "no record"
        want = self.plan[i]
        if (
            rec.get("spec_sha256") != self.identity["spec_sha256"]
            or rec.get("part") != i
            or rec.get("rows") != len(want)
            or rec.get("variants_sha256") != variants_digest(want)
        ):
            return "its record belongs to another plan"
        if sha256_file(self.part(i)) != rec.get("sha256"):
            return "checksum mismatch (the file changed after it was written)"
        return None

    def write_part(self, i: int, df: pd.DataFrame) -> None:
        """Write part i: table to a temporary name, record (with its sha256), then rename."""
        v = self.plan[i]

        def write(tmp):
            df.to_parquet(tmp, index=False)
            write_json(
                self.record(i),
                {
                    "format": PART_FORMAT,
                    "part": i,
                    "spec_sha256": self.identity["spec_sha256"],
                    "first": int(v.min()),
                    "last": int(v.max()),
                    "rows": len(v),
                    "variants_sha256": variants_digest(v),
                    "sha256": sha256_file(tmp),
                },
            )

        atomic_write(self.part(i), write)

    def read_part(self, i: int) -> pd.DataFrame:
        """Part i as a table, refused unless its variant column is exactly the plan's."""
        df = pd.read_parquet(self.part(i))
        if not np.array_equal(df["variant"].to_numpy(np.int64), np.asarray(self.plan[i], np.int64)):
            raise StoreError(self.part(i), "its variant column does not match the plan; not merged")
        return df

    # ------------------------------------------------------------------ preparing OUT
    def prepare(self, resume: bool, force: bool, outputs: list[str]) -> None:
        """Create or check OUT for this run (under the lock, before any simulation).

        Every check runs before anything is deleted: a refusal leaves OUT as it was.

        Args:
            resume: keep the parts of the same run. force: replace another spec's run.
            outputs: names (relative to OUT) of the files the run will write besides parts.
        """
        if os.path.exists(self.out) and not os.path.isdir(self.out):
            raise StoreError("--out", f"{self.out} exists and is not a folder")
        try:
            os.makedirs(self.out, exist_ok=True)
        except OSError as exc:
            raise io_error(self.out, exc) from None
        self.lock.acquire()
        old = self.read_manifest()
        same = old is not None and all(old.get(k) == self.identity.get(k) for k in IDENTITY)
        self._check_manifest(old, same, resume, force)
        try:
            os.makedirs(self.parts, exist_ok=True)
        except OSError as exc:
            raise io_error(self.parts, exc) from None
        self.remove_temporaries()
        ours_parts = [i for i in self._part_indices() if self.read_record(i) is not None]
        if same and not resume and not force and ours_parts:
            raise StoreError(
                "--out",
                f"{self.out} already holds parts of this spec; use --resume to "
                "continue it or --force to start over",
            )
        listed = self._verified_files(old)
        self._check_outputs([RESULTS, *outputs], listed)
        self._check_part_records()
        if not resume:  # start over: remove what this folder's runs wrote
            for name in listed:
                remove_quietly(os.path.join(self.out, name))
            for i in ours_parts:
                remove_quietly(self.part(i))
                remove_quietly(self.record(i))
        self.write_manifest(files=old.get("files", {}) if (old and same and resume) else {})

    def _check_manifest(self, old: dict | None, same: bool, resume: bool, force: bool) -> None:
        """Refuse an OUT whose contents this run may not take over: foreign files (no
        manifest) unless forced or resumed, another run on resume, another spec unless
        forced. ``same``: the manifest ``old`` matches this run's :data:`IDENTITY`."""
        if old is None:
            foreign = [e for e in self._entries() if e not in (LOCK, "parts")]
            if foreign and not force and not resume:
                raise StoreError(
                    "--out",
                    f"{self.out} exists and is not a jaxquad sweep folder "
                    f"(it holds {foreign[0]!r}); use another --out, or --force "
                    "to write beside those files (jaxquad never deletes them)",
                )
        elif resume and not same:
            raise StoreError(
                "--resume",
                f"{self.out} holds a run of a different spec (or chunk size) "
                f"({old.get('spec')!r}, sha256 {str(old.get('spec_sha256'))[:12]}); "
                "refusing to mix results: use another --out, or --force to start over",
            )
        elif not same and not force:
            raise StoreError(
                "--out",
                f"{self.out} holds results of another spec ({old.get('spec')!r}); "
                "use --force to replace them or --out to choose another folder",
            )

    def _check_part_records(self) -> None:
        """Refuse a part file of the plan without a record: jaxquad did not write it."""
        for i in range(len(self.plan)):
            if os.path.exists(self.part(i)) and self.read_record(i) is None:
                raise StoreError(
                    "--out",
                    f"{self.part(i)} was not written by jaxquad (no record "
                    f"{os.path.basename(self.record(i))}); move it away or "
                    "use another --out",
                )

    def _entries(self) -> list[str]:
        """Names in OUT, sorted."""
        return sorted(os.listdir(self.out))

    def _part_indices(self) -> list[int]:
        """Indices of the part tables present in OUT/parts, sorted."""
        out = []
        for name in os.listdir(self.parts):
            m = re.match(r"^part-(\d{5,})\.parquet$", name)
            if m:
                out.append(int(m.group(1)))
        return sorted(out)

    def _verified_files(self, old: dict | None) -> list[str]:
        """Files the old manifest lists that are unchanged (refuses if one was changed)."""
        if not old:
            return []
        names = []
        for name, digest in (old.get("files") or {}).items():
            if os.path.basename(name) != name or name in (MANIFEST, LOCK):
                continue  # only plain names in OUT; never the lock
            path = os.path.join(self.out, name)
            if not os.path.exists(path):
                continue
            if sha256_file(path) != digest:
                raise StoreError(
                    "--out",
                    f"{path} was changed since jaxquad wrote it; move it away "
                    "(jaxquad will not overwrite or delete it) or use another --out",
                )
            names.append(name)
        return names

    def _check_outputs(self, outputs: list[str], listed: list[str]) -> None:
        """Refuse to overwrite an output that exists and that no manifest lists (``listed``)."""
        for name in outputs:
            path = os.path.join(self.out, name)
            if os.path.exists(path) and name not in listed:
                raise StoreError(
                    "--out",
                    f"{path} exists and jaxquad cannot verify that it wrote it "
                    "(no manifest lists it); move it away or use another --out",
                )

    def remove_temporaries(self) -> None:
        """Delete jaxquad's temporary files (``NAME.tmp-PID``) left by a killed or failed run
        (safe under the lock: no other jaxquad process writes here)."""
        for folder in (self.out, self.parts):
            for name in os.listdir(folder):
                if _TMP.match(name):
                    remove_quietly(os.path.join(folder, name))

    # ------------------------------------------------------------------ merging
    def merge(self, provenance: dict | None = None) -> tuple[pd.DataFrame, dict]:
        """Verify every part, concatenate them in variant order into ``results.parquet``
        (with ``provenance`` as the JSON string ``attrs["jaxquad"]`` of its metadata).

        Returns:
            (the table, {part index: sha256}).
        """
        bad = {i: why for i in range(len(self.plan)) if (why := self.verify_part(i))}
        if bad:
            i, why = next(iter(bad.items()))
            raise StoreError(
                self.out,
                f"{len(bad)} of {len(self.plan)} parts missing or failing "
                f"verification (first: {part_name(i)}: {why}); run again "
                "with --resume",
            )
        df = pd.concat([self.read_part(i) for i in range(len(self.plan))], ignore_index=True)
        df = df.sort_values("variant", kind="stable").reset_index(drop=True)
        n = self.identity["variants"]
        if len(df) != n or not np.array_equal(df["variant"].to_numpy(np.int64), np.arange(n)):
            raise StoreError(
                self.out,
                f"the parts hold {len(df)} rows, not exactly one row per "
                f"variant 0..{n - 1}; not merged",
            )
        if provenance is not None:
            df.attrs["jaxquad"] = json.dumps(provenance, sort_keys=True)
        write_parquet(df, os.path.join(self.out, RESULTS))
        return df, {i: self.read_record(i)["sha256"] for i in range(len(self.plan))}

    def finish(self, parts_sha: dict, outputs: list[str]) -> None:
        """Record the sha256 of every file this run wrote in the manifest."""
        files = {}
        for name in [RESULTS, *outputs]:
            path = os.path.join(self.out, name)
            if os.path.exists(path):
                files[name] = sha256_file(path)
        self.write_manifest(files=files, parts_sha=parts_sha)
