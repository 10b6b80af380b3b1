"""The output folder of a batch run: manifest, one result per file, journal.

Layout under the ``--out`` folder::

    manifest.json          the job: kind, methods, settings, robot profile, files [{file, dataset, key}]
                           (+ ``last_run``: engine, workers, done/failed counts, once a run ends)
    results/<key>.json     one file's entry (``"error"`` in it = failed), sorted keys, written atomically
    results/<key>.npz      its per-frame arrays (compare: every PoseEvaluation field per method)
    motions/<key>.json     ``retarget batch``: the motion file made from it
    journal.jsonl          one line per finished file: run id, key, ok, worker, time (provenance only)

A result file exists only once everything it refers to (arrays, motion) is on disk: it is
written last, by rename. Result files hold nothing about who computed them or when, so
they are identical whichever engine ran them; wall-clock measurements
(:data:`MEASURED_KEYS`) are the exception.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from retarget.errors import InputError
from retarget.metrics.pose import PoseEvaluation
from retarget.motion.path import _jsonable, write_atomic

#: Manifest ``format`` tag.
MANIFEST_FORMAT = "qt-retarget-batch/1"
#: Metrics that are measured wall time, not results: the only values that differ between runs.
MEASURED_KEYS: tuple[str, ...] = ("ms_per_frame",)
#: Manifest fields a resumed run must share with the run it continues.
JOB_FIELDS: tuple[str, ...] = ("kind", "methods", "settings", "robot_profile")


class Recording(NamedTuple):
    """One input file: its path as given, its dataset, and its key in the output folder."""

    file: str
    dataset: str
    key: str


def stable_json(obj: Any) -> str:
    """``obj`` as JSON with sorted keys, NaN/inf as null and Python's shortest round-trip floats."""
    return json.dumps(_jsonable(obj), sort_keys=True, indent=1, allow_nan=False) + "\n"


def without_measured(obj: Any) -> Any:
    """``obj`` without the wall-clock keys (:data:`MEASURED_KEYS`) at any depth."""
    if isinstance(obj, Mapping):
        return {k: without_measured(v) for k, v in obj.items() if k not in MEASURED_KEYS}
    if isinstance(obj, (list, tuple)):
        return [without_measured(v) for v in obj]
    return obj


_UNSAFE = re.compile(r"[^A-Za-z0-9._\-]+")


def recording_keys(rel_paths: Sequence[str]) -> list[str]:
    """Unique, filesystem-safe keys for files given by their path relative to their input
    (``set/a.csv`` -> ``set/a``); a repeated key gets ``~2``, ``~3``... in input order."""
    keys: list[str] = []
    seen: set[str] = set()
    for rel in rel_paths:
        parts = [(_UNSAFE.sub("_", p).strip(".") or "_") for p in Path(rel).with_suffix("").parts if p not in ("/", "")]
        base = "/".join(parts) or "_"
        key, n = base, 1
        while key.lower() in seen:  # case-insensitive filesystems too
            n += 1
            key = f"{base}~{n}"
        seen.add(key.lower())
        keys.append(key)
    return keys


# ----------------------------------------------------------------------------- arrays
def encode_evaluations(evaluations: Mapping[str, Any]) -> dict[str, Any]:
    """Every field of every evaluation (a dataclass, e.g. PoseEvaluation) as ``"<method>.<field>"``
    arrays (None fields left out), for an exact round trip through ``.npz``."""
    import numpy as np

    out: dict[str, Any] = {}
    for method, ev in evaluations.items():
        for f in dataclasses.fields(ev):
            value = getattr(ev, f.name)
            if value is not None:
                out[f"{method}.{f.name}"] = np.asarray(value)
    return out


def decode_evaluations(arrays: Mapping[str, Any], methods: Iterable[str]) -> dict[str, Any]:
    """:func:`encode_evaluations` undone: method -> PoseEvaluation (0-d arrays back to Python scalars)."""
    out: dict[str, Any] = {}
    for method in methods:
        fields = {}
        for f in dataclasses.fields(PoseEvaluation):
            a = arrays.get(f"{method}.{f.name}")
            if a is not None:
                fields[f.name] = a.item() if a.ndim == 0 else a
        if fields:
            out[method] = PoseEvaluation(**fields)
    return out


def _replace_atomic(path: Path, write: Any) -> None:
    """Call ``write(binary_file)`` on a temporary file beside ``path``, fsync, rename over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ----------------------------------------------------------------------------- store
class ResultStore:
    """The output folder of one batch job (see the module docstring)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self.manifest_path = self.root / "manifest.json"
        self.journal_path = self.root / "journal.jsonl"
        self.results_dir = self.root / "results"
        self.motions_dir = self.root / "motions"

    def create(self) -> "ResultStore":
        """Make the folder (the CLI checked it before any work: ``retarget.cli._io.check_output_dir``)."""
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{self.root}: cannot create the output folder ({exc.strerror})") from None
        return self

    # ------------------------------------------------------------- manifest
    def read_manifest(self) -> dict[str, Any] | None:
        """The manifest, or None if the folder holds no batch job."""
        try:
            text = self.manifest_path.read_text()
        except FileNotFoundError:
            return None
        try:
            manifest = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"unreadable manifest ({exc.msg})", file=str(self.manifest_path)) from None
        if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
            raise InputError(f"not a batch manifest (expected \"format\": \"{MANIFEST_FORMAT}\")",
                             file=str(self.manifest_path))
        return manifest

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:

        write_atomic(self.manifest_path, stable_json({**manifest, "format": MANIFEST_FORMAT}))

    def has_results(self) -> bool:
        return self.results_dir.is_dir() and any(self.results_dir.rglob("*.json"))

    def discard(self) -> None:
        """Remove every result, motion and the journal (a fresh start)."""
        for d in (self.results_dir, self.motions_dir):
            shutil.rmtree(d, ignore_errors=True)
        self.journal_path.unlink(missing_ok=True)

    # ------------------------------------------------------------- per file
    def result_path(self, key: str) -> Path:
        return self.results_dir / f"{key}.json"

    def arrays_path(self, key: str) -> Path:
        return self.results_dir / f"{key}.npz"

    def motion_path(self, key: str) -> Path:
        return self.motions_dir / f"{key}.json"

    def read_entry(self, key: str) -> dict[str, Any] | None:
        """The stored entry of ``key`` (None if missing or unreadable: then it is redone)."""
        try:
            entry = json.loads(self.result_path(key).read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None
        return entry if isinstance(entry, dict) else None

    def finished(self, key: str) -> bool:
        """A result without error exists (with its arrays, if it has any)."""
        entry = self.read_entry(key)
        if entry is None or "error" in entry:
            return False
        return not entry.get("_arrays") or self.arrays_path(key).is_file()

    def read_arrays(self, key: str) -> dict[str, Any]:
        import numpy as np

        path = self.arrays_path(key)
        if not path.is_file():
            return {}
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}

    def write_result(self, key: str, entry: Mapping[str, Any], arrays: Mapping[str, Any] | None = None,
                     motions: Mapping[str, str] | None = None) -> Path:
        """Store one file's outcome: arrays and motions first, the entry last (its presence = done)."""
        import numpy as np

        entry = dict(entry)
        self.arrays_path(key).unlink(missing_ok=True)
        if arrays:
            _replace_atomic(self.arrays_path(key), lambda fh: np.savez(fh, **dict(arrays)))
            entry["_arrays"] = True
        for name, text in (motions or {}).items():
            _replace_atomic(self.motions_dir / name, lambda fh, t=text: fh.write(t.encode()))
        path = self.result_path(key)
        text = stable_json(entry)
        _replace_atomic(path, lambda fh: fh.write(text.encode()))
        return path

    def log(self, record: Mapping[str, Any]) -> None:
        """Append one provenance line to the journal (flushed: a killed client keeps it)."""
        line = json.dumps(dict(record), sort_keys=True)
        with open(self.journal_path, "a", encoding="utf-8") as fh:
            fh.write(line + "\n")

    def journal(self) -> list[dict[str, Any]]:
        """Every complete journal line (a torn last line is ignored)."""
        try:
            lines = self.journal_path.read_text().splitlines()
        except FileNotFoundError:
            return []
        out = []
        for line in lines:
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out


def public_entry(entry: Mapping[str, Any]) -> dict[str, Any]:
    """A stored entry without the store's own bookkeeping keys."""
    return {k: v for k, v in entry.items() if not k.startswith("_")}
