"""Allowed roots: every file the studio reads or writes resolves inside one of them.

A request names a file as ``(root index, relative path)``. Absolute paths, ``..``
components, backslashes, NUL bytes and symbolic links that leave the root are
refused (:class:`PathRefused`, an :class:`~retarget.errors.InputError`) before the
file system is touched for anything else.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from retarget.errors import InputError

#: Upload / export file names: a plain name, no directories.
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.+-]{0,127}$")
#: Entries a listing shows at most.
MAX_LISTING = 2000


class PathRefused(InputError):
    """A path outside the allowed roots (or malformed)."""


@dataclass(frozen=True)
class Root:
    """One allowed folder.

    Attributes:
        label: shown in the page (the folder's name, made unique).
        path: the resolved folder.
        writable: exports may be written here.
    """

    label: str
    path: Path
    writable: bool = True


def make_roots(folders: Sequence[str | os.PathLike[str]], *, read_only: Sequence[str | os.PathLike[str]] = ()) -> tuple[Root, ...]:
    """Roots from folder paths (resolved; each must exist); ``read_only`` ones refuse writes."""
    roots: list[Root] = []
    seen: set[Path] = set()
    for folder, writable in [(f, True) for f in folders] + [(f, False) for f in read_only]:
        p = Path(folder).expanduser().resolve()
        if not p.is_dir():
            raise InputError("root is not a folder", file=str(folder))
        if p in seen:
            continue
        seen.add(p)
        label = p.name or str(p)
        taken = {r.label for r in roots}
        k = 2
        base = label
        while label in taken:
            label, k = f"{base} ({k})", k + 1
        roots.append(Root(label, p, writable))
    return tuple(roots)


def check_relative(rel: str) -> PurePosixPath:
    """``rel`` as a relative POSIX path without ``..``; raises :class:`PathRefused`."""
    if not isinstance(rel, str):
        raise PathRefused("path must be a string")
    if "\x00" in rel or "\\" in rel:
        raise PathRefused(f"path {rel!r} contains a forbidden character")
    if rel.startswith("/") or re.match(r"^[A-Za-z]:", rel) or rel.startswith("~"):
        raise PathRefused(f"absolute path {rel!r} refused: name a file relative to a root")
    p = PurePosixPath(rel)
    if any(part == ".." for part in p.parts):
        raise PathRefused(f"path {rel!r} refused: '..' is not allowed")
    return p


def _inside(path: Path, root: Path) -> bool:
    try:
        path.relative_to(root)
        return True
    except ValueError:
        return False


class Roots:
    """The allowed roots and the operations that respect them."""

    def __init__(self, roots: Sequence[Root]) -> None:
        self.roots = tuple(roots)

    def root(self, index: int) -> Root:
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(self.roots):
            raise PathRefused(f"unknown root {index!r}: {len(self.roots)} root(s) configured")
        return self.roots[index]

    def resolve(self, index: int, rel: str, *, must_exist: bool = True) -> Path:
        """The real path of ``rel`` in root ``index``; refused if it (or a link on the way) leaves the root."""
        root = self.root(index)
        p = check_relative(rel)
        target = (root.path / p).resolve()
        if not _inside(target, root.path):
            raise PathRefused(f"path {rel!r} leaves its root (symbolic link?)")
        if must_exist and not target.exists():
            raise InputError(f"no such file in {root.label}: {rel}")
        return target

    def writable(self, index: int, rel: str) -> Path:
        """A path to write ``rel`` to: inside a writable root, not an existing link or folder."""
        root = self.root(index)
        if not root.writable:
            raise PathRefused(f"root {root.label!r} is read-only")
        p = check_relative(rel)
        if not p.name or not _SAFE_NAME.match(p.name):
            raise PathRefused(f"invalid file name {p.name!r}: use letters, digits, ' _.+-'")
        lexical = root.path / p
        if lexical.is_symlink():
            raise PathRefused(f"{rel!r} is a symbolic link; refusing to write through it")
        target = self.resolve(index, rel, must_exist=False)
        if target.is_dir():
            raise PathRefused(f"{rel!r} is a folder")
        parent = target.parent
        if not _inside(parent, root.path):
            raise PathRefused(f"path {rel!r} leaves its root")
        parent.mkdir(parents=True, exist_ok=True)
        if not _inside(parent.resolve(), root.path):
            raise PathRefused(f"path {rel!r} leaves its root (symbolic link?)")
        return target

    def listing(self, index: int, rel: str = "") -> dict:
        """Folders and files of one folder in a root (links leaving the root are left out)."""
        root = self.root(index)
        folder = self.resolve(index, rel or ".", must_exist=True)
        if not folder.is_dir():
            raise InputError(f"not a folder: {rel}")
        dirs, files = [], []
        for entry in sorted(folder.iterdir(), key=lambda e: e.name.lower())[:MAX_LISTING]:
            if entry.name.startswith("."):
                continue
            real = entry.resolve()
            if not _inside(real, root.path):
                continue
            relp = real.relative_to(root.path).as_posix()
            if real.is_dir():
                dirs.append({"name": entry.name, "path": relp})
            elif real.is_file():
                files.append({"name": entry.name, "path": relp, "bytes": real.stat().st_size})
        here = folder.relative_to(root.path).as_posix()
        return {"root": index, "path": "" if here == "." else here, "dirs": dirs, "files": files}

    def describe(self) -> list[dict]:
        return [{"index": i, "label": r.label, "writable": r.writable} for i, r in enumerate(self.roots)]

    def locate(self, path: str | os.PathLike[str]) -> tuple[int, str] | None:
        """``(root index, relative path)`` of an existing file, if it lies in a root."""
        real = Path(path).expanduser().resolve()
        for i, r in enumerate(self.roots):
            if _inside(real, r.path) and real.is_file():
                return i, real.relative_to(r.path).as_posix()
        return None


def safe_upload_name(name: str) -> str:
    """The base name of an uploaded file, checked (no folders, tame characters)."""
    base = str(name)
    if "/" in base or "\\" in base or not _SAFE_NAME.match(base):
        raise PathRefused(f"invalid upload name {name!r}: use letters, digits, ' _.+-'")
    return base
