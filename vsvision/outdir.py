"""Output folders that a command owns: a rerun replaces what it wrote before.

A command writing a folder (``run``, ``reproduce``, ``render``) records the files it wrote in
the folder's manifest (``.vsvision-outputs``, one path a line, relative to the folder). Into a
folder that has one, a rerun writes its files and then removes those the manifest lists that it
did not write again (a stale ``video.mp4``). A folder that holds anything else — files
vsvision did not write — is refused unless ``overwrite``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .errors import ConfigError
from .io import make_writable_folder, write_text_atomic

MANIFEST = ".vsvision-outputs"


def _listed(folder: Path) -> set[str]:
    m = folder / MANIFEST
    if not m.is_file():
        return set()
    return {line for line in m.read_text(encoding="utf-8").splitlines() if line.strip()}


def claim_folder(path: str | os.PathLike, overwrite: bool = False,
                 flag: str = "--overwrite") -> set[str]:
    """Make ``path`` a folder this command may write; returns what its manifest lists.

    Raises
    ------
    ConfigError
        ``path`` is a file, or a folder holding files that no vsvision manifest lists (and
        not ``overwrite``).
    """
    if not str(path).strip():
        raise ConfigError("--out: an empty path")
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{folder}: exists and is not a folder")
    make_writable_folder(folder, str(folder))
    listed = _listed(folder)
    if not overwrite:
        tops = {p.split("/", 1)[0] for p in listed}
        foreign = sorted(p.name for p in folder.iterdir()
                         if p.name != MANIFEST and p.name not in tops)
        if foreign:
            shown = ", ".join(foreign[:3]) + (", …" if len(foreign) > 3 else "")
            raise ConfigError(f"{folder}: holds files vsvision did not write ({shown}): choose "
                              f"another folder or pass {flag}")
    return listed


def release_folder(path: str | os.PathLike, written: list[str | os.PathLike],
                   listed: set[str]) -> None:
    """Record ``written`` (paths in ``path``) as the folder's outputs and remove what
    ``listed`` (the previous manifest) holds beyond them."""
    folder = Path(path)
    rel = set()
    for p in written:
        q = Path(p)
        try:
            q = q.relative_to(folder)
        except ValueError:
            pass                                       # already relative to the folder
        rel.add(q.as_posix())
    tops = {r.split("/", 1)[0] for r in rel}
    for old in sorted(listed - rel):
        top = old.split("/", 1)[0]
        target = folder / (top if top not in tops else old)
        if target.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        elif target.exists():
            target.unlink()
    write_text_atomic(folder / MANIFEST, "".join(f"{r}\n" for r in sorted(rel)))


__all__ = ["MANIFEST", "claim_folder", "release_folder"]
