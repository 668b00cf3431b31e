"""Checkpoint artifacts on disk: a file of any suffix, or a directory.

What a training writes is its kind's business (`torch.save` to `<key>.pt`, `np.savez` to
`<key>.npz`, a directory of files); the store and the workers treat every shape alike: one
sha256 (a directory's over its files, in sorted relative-path order, with their names), one
size, one move into place, one removal. No database here.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path


def _files_of(directory: Path) -> list[tuple[str, Path]]:
    """(relative posix path, file) of every file under `directory`, in sorted path order."""
    found = [(f.relative_to(directory).as_posix(), f) for f in directory.rglob("*") if f.is_file()]
    return sorted(found)


def file_sha256(path: str | Path) -> str:
    """sha256 of a checkpoint file; of a directory, over its files in sorted relative-path
    order, each as its name, a NUL and its own sha256 (so renaming a file changes it too)."""
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        for rel, f in _files_of(path):
            h.update(rel.encode() + b"\0" + file_sha256(f).encode() + b"\n")
        return h.hexdigest()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def artifact_bytes(path: str | Path) -> int:
    """Size of a checkpoint file, or the sum of a checkpoint directory's files."""
    path = Path(path)
    if path.is_dir():
        return sum(f.stat().st_size for _, f in _files_of(path))
    return path.stat().st_size


def remove_artifact(path: str | Path) -> None:
    """Remove a checkpoint file or directory if it is there."""
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def replace_artifact(src: str | Path, dst: str | Path) -> None:
    """Move a checkpoint file or directory to `dst`, replacing whatever is there. A file moves
    in one atomic rename; a directory there is first set aside, then removed, so `dst` is never
    a mixture of the old and the new."""
    src, dst = Path(src), Path(dst)
    if dst.is_dir() and not dst.is_symlink():
        aside = dst.with_name(dst.name + ".replaced")
        remove_artifact(aside)
        os.replace(dst, aside)
        os.replace(src, dst)
        shutil.rmtree(aside)
        return
    if src.is_dir() and (dst.exists() or dst.is_symlink()):
        dst.unlink()  # a directory replaces no file in one rename
    os.replace(src, dst)
