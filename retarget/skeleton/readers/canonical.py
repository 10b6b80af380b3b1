"""This project's own skeleton file, ``.skel.json``: a lossless copy of a Demonstration.

Why JSON (not NPZ): it is plain text that any language reads, diffs well, needs
no pickle (NPZ would need ``allow_pickle`` for the free-form ``metadata``), and
Python writes floats with ``repr``, the shortest string that parses back to the
same double, so positions round-trip bit for bit. The cost is size (~20 bytes
per coordinate); write ``.skel.json.gz`` to have it gzip-compressed.

Layout (one object)::

    {"format": "retarget.skeleton", "version": 1,
     "reader": "kinect_v2", "source": "...", "frame": "performer", "kind": "motion",
     "joint_names": [...], "times": [s...],
     "positions": [[[x, y, z] per joint] per frame],      # metres
     "valid": [[bool per joint] per frame], "confidence": [[0..1] per frame],
     "labels": null | [...], "segments": [[label, start, stop]...],
     "repairs": [[frame, joint|null, reason, action]...],
     "metadata": {...}}

Values JSON has no type for are tagged so that they come back as they went in:
``{"__tuple__": [...]}``, ``{"__ndarray__": [...], "dtype": "float64",
"shape": [...]}``, ``{"__npscalar__": v, "dtype": ...}``, ``{"__float__": "nan"}``
and ``{"__dict__": [[key, value]...]}`` (dicts with non-string or ``__`` keys).
Non-finite numbers are written as ``{"__float__": ...}``, so the file is strict JSON.
"""

from __future__ import annotations

import gzip
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration, Repair, Segment
from retarget.bounds import MAX_FILE_MB, read_bytes_bounded
from retarget.motion.path import write_atomic

FORMAT = "canonical"
FILE_FORMAT = "retarget.skeleton"
VERSION = 1
EXTENSION = ".skel.json"

_TAGS = ("__tuple__", "__ndarray__", "__npscalar__", "__float__", "__dict__")

#: JSON Schema of the format, shipped in the package (``retarget/skeleton/skel.schema.json``).
SCHEMA_FILE = "skel.schema.json"


def schema() -> dict[str, Any]:
    """The format's JSON Schema (draft 2020-12) as a dict (docs/formats.md describes it)."""
    from importlib import resources

    return json.loads(resources.files("retarget.skeleton").joinpath(SCHEMA_FILE).read_text(encoding="utf-8"))


def looks_like(head: str) -> bool:
    s = head.lstrip()
    return s.startswith("{") and f'"{FILE_FORMAT}"' in s[:4096]


# ------------------------------------------------------------------ encoding
def _enc_float(v: float) -> Any:
    return v if math.isfinite(v) else {"__float__": repr(v)}


def _enc_array_data(a: np.ndarray) -> Any:
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        return _enc(a.astype(object).tolist())
    return a.tolist()


def _enc(x: Any) -> Any:
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, int) and not isinstance(x, np.integer):
        return x
    if isinstance(x, float):
        return _enc_float(x)
    if isinstance(x, np.ndarray):
        if x.dtype.kind not in "biufU":
            raise TypeError(f"cannot store a numpy array of dtype {x.dtype} losslessly")
        return {"__ndarray__": _enc_array_data(x), "dtype": x.dtype.str, "shape": list(x.shape)}
    if isinstance(x, np.generic):
        if x.dtype.kind not in "biufU":
            raise TypeError(f"cannot store a numpy scalar of dtype {x.dtype} losslessly")
        item = x.item()
        return {"__npscalar__": _enc_float(item) if isinstance(item, float) else item,
                "dtype": x.dtype.str}
    if isinstance(x, tuple):
        return {"__tuple__": [_enc(v) for v in x]}
    if isinstance(x, list):
        return [_enc(v) for v in x]
    if isinstance(x, dict):
        if all(isinstance(k, str) and not k.startswith("__") for k in x):
            return {k: _enc(v) for k, v in x.items()}
        return {"__dict__": [[_enc(k), _enc(v)] for k, v in x.items()]}
    raise TypeError(f"cannot store {type(x).__name__} in a skeleton file (value {x!r:.60})")


def _dec_floats(x: Any) -> np.ndarray:
    """A float array of ``x`` (nested lists of numbers, as :func:`_enc_array_data` writes them):
    parsed by NumPy at once, walked value by value only when it holds encoded non-finite values."""
    try:
        return np.array(x, dtype=float)
    except (TypeError, ValueError):  # {"__float__": "nan"} entries (or malformed: judged later)
        return np.array(_dec(x), dtype=float)


def _dec(x: Any) -> Any:
    if isinstance(x, list):
        return [_dec(v) for v in x]
    if not isinstance(x, dict):
        return x
    if "__float__" in x:
        return float(x["__float__"])
    if "__tuple__" in x:
        return tuple(_dec(v) for v in x["__tuple__"])
    if "__ndarray__" in x:
        dtype = np.dtype(x["dtype"])
        data = _dec(x["__ndarray__"])
        return np.array(data, dtype=dtype).reshape(x["shape"])
    if "__npscalar__" in x:
        return np.dtype(x["dtype"]).type(_dec(x["__npscalar__"]))
    if "__dict__" in x:
        out = {}
        for k, v in x["__dict__"]:
            k = _dec(k)
            out[tuple(k) if isinstance(k, list) else k] = _dec(v)
        return out
    return {k: _dec(v) for k, v in x.items()}


def to_dict(demo: Demonstration) -> dict[str, Any]:
    """The JSON-ready object for ``demo`` (see the module docstring)."""
    pos = demo.positions
    return {
        "format": FILE_FORMAT,
        "version": VERSION,
        "reader": demo.format,
        "source": demo.source,
        "frame": demo.frame,
        "kind": demo.kind,
        "joint_names": list(demo.joint_names),
        "times": _enc_array_data(demo.times),
        "positions": _enc_array_data(pos),
        "valid": demo.valid.tolist(),
        "confidence": _enc_array_data(demo.confidence),
        "labels": None if demo.labels is None else list(demo.labels),
        "segments": [[s.label, int(s.start), int(s.stop)] for s in demo.segments],
        "repairs": [[int(r.frame), r.joint, r.reason, r.action] for r in demo.repairs],
        "metadata": _enc(dict(demo.metadata)),
    }


def from_dict(d: Any, *, file: str | None = None) -> Demonstration:
    """Inverse of :func:`to_dict`; malformed content raises :class:`InputError`."""
    if not isinstance(d, dict) or d.get("format") != FILE_FORMAT:
        raise InputError(f"not a {FILE_FORMAT} file (missing \"format\": \"{FILE_FORMAT}\")",
                         file=file)
    if d.get("version") != VERSION:
        raise InputError(f"unsupported version {d.get('version')!r}; this reader knows "
                         f"{VERSION}", file=file)
    required = ("joint_names", "times", "positions", "valid", "confidence")
    for key in required:
        if key not in d:
            raise InputError(f"missing field {key!r}", file=file)
    for key, allowed in (("frame", ("performer", "torso")), ("kind", ("motion", "key_poses"))):
        if d.get(key, allowed[0]) not in allowed:
            raise InputError(f"{key} {d.get(key)!r} is not one of {', '.join(allowed)}", file=file)
    try:
        names = tuple(str(n) for n in d["joint_names"])
        times = _dec_floats(d["times"])
        positions = _dec_floats(d["positions"])
        n = times.shape[0] if times.ndim == 1 else -1
        if positions.size == 0 and n == 0:
            positions = positions.reshape(0, len(names), 3)
        valid = np.array(d["valid"], dtype=bool)
        confidence = _dec_floats(d["confidence"])
        if n == 0:
            valid = valid.reshape(0, len(names))
            confidence = confidence.reshape(0, len(names))
        if positions.shape != (n, len(names), 3):
            raise InputError(f"positions have shape {positions.shape}, expected "
                             f"({n}, {len(names)}, 3)", file=file)
        if valid.shape != (n, len(names)) or confidence.shape != (n, len(names)):
            raise InputError(f"valid/confidence have shapes {valid.shape}/{confidence.shape}, "
                             f"expected ({n}, {len(names)})", file=file)
        if n == 0:
            raise InputError("no frames", file=file)
        labels = d.get("labels")
        return Demonstration(
            positions=positions,
            joint_names=names,
            times=times,
            valid=valid,
            confidence=confidence,
            source=str(d.get("source", "")),
            format=str(d.get("reader", "")),
            frame=d.get("frame", "performer"),
            kind=d.get("kind", "motion"),
            labels=None if labels is None else tuple(str(s) for s in labels),
            segments=tuple(Segment(str(a), int(b), int(c)) for a, b, c in d.get("segments", ())),
            repairs=tuple(Repair(int(f), None if j is None else str(j), str(r), str(a))
                          for f, j, r, a in d.get("repairs", ())),
            metadata=_dec(d.get("metadata", {})),
        )
    except InputError:
        raise
    except (TypeError, ValueError, KeyError) as exc:
        raise InputError(f"malformed skeleton file ({exc})", file=file) from None


def write(demo: Demonstration, path: str | Path) -> Path:
    """Write ``demo`` to ``path`` (gzip if it ends in ``.gz``) atomically."""
    p = Path(path)
    text = json.dumps(to_dict(demo), allow_nan=False, separators=(",", ":"))
    if p.suffix == ".gz":
        import os
        import tempfile

        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(gzip.compress(text.encode("utf-8")))
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    else:
        write_atomic(p, text)
    return p


def read(path: str | Path) -> Demonstration:
    """Read a ``.skel.json`` (or ``.skel.json.gz``) file."""
    p = Path(path)
    raw = read_bytes_bounded(p, what="recording")
    if raw[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(raw)) as gz:  # bounded: a small file may inflate hugely
                limit = int(MAX_FILE_MB.value() * 1e6)
                raw = gz.read(limit + 1)
            if len(raw) > limit:
                MAX_FILE_MB.check(len(raw) / 1e6, file=str(p))
        except (OSError, EOFError) as exc:
            raise InputError(f"corrupt gzip data ({exc})", file=str(p)) from None
    if not raw.strip():
        raise InputError("file is empty", file=str(p))
    try:
        d = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", file=str(p)) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON ({exc.msg})", file=str(p), line=exc.lineno) from None
    except RecursionError:
        raise InputError("JSON nested too deeply", file=str(p)) from None
    return from_dict(d, file=str(p))
