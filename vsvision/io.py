"""File plumbing: atomic writers and TOML reading.

Every output file is written to a temporary file in the same folder and renamed over the target,
so a reader never sees a half-written file and an interrupted run loses nothing already written.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .errors import ConfigError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()
#: Test hook: ``VSVISION_TEST_SIGNAL_ON_WRITE=NAME`` sends this process SIGINT (or the signal
#: of ``VSVISION_TEST_SIGNAL``) while a file of that name is being written, before its rename.
_SIGNAL_ON_WRITE = os.environ.get("VSVISION_TEST_SIGNAL_ON_WRITE", "")


def _signal_self() -> None:
    import signal

    name = os.environ.get("VSVISION_TEST_SIGNAL", "INT")
    os.kill(os.getpid(), signal.SIGTERM if name == "TERM" else signal.SIGINT)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO]:
    """Open a temporary file beside ``path``; rename it over ``path`` on success.

    On an exception (including ``KeyboardInterrupt``) the temporary file is removed and any
    previous ``path`` is left untouched.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if _SIGNAL_ON_WRITE and path.name == _SIGNAL_ON_WRITE:
            _signal_self()                       # test hook: interrupted while writing
        publish(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def check_output_file(path: str | os.PathLike, inputs: tuple = (), what: str = "--out"
                      ) -> Path:
    """A file a command may write: not empty, not one of its ``inputs``, not a folder, a
    device or another non-regular file, in a folder that exists (or can be made) and is
    writable. Returns it as a :class:`~pathlib.Path`.

    Raises
    ------
    ConfigError
        One line naming the path and what is wrong.
    """
    if not str(path).strip():
        raise ConfigError(f"{what}: an empty path")
    p = Path(os.path.normpath(path))
    if p.name in ("", ".", ".."):
        raise ConfigError(f"{what} {path}: names a folder, not a file")
    if p.exists():
        if p.is_dir():
            raise ConfigError(f"{what} {p}: is a folder, not a file")
        if not p.is_file():
            raise ConfigError(f"{what} {p}: not a regular file (a device or a pipe)")
        for i in inputs:
            try:
                if Path(i).exists() and p.samefile(i):
                    raise ConfigError(f"{what} {p}: is one of the inputs (it would be "
                                      f"overwritten)")
            except OSError:
                continue
    make_writable_folder(p.parent, f"{what} {p}")
    return p


def make_writable_folder(folder: str | os.PathLike, name: str) -> Path:
    """Make ``folder`` (and its parents) if missing and check it is a writable folder; a
    :class:`ConfigError` prefixed by ``name`` otherwise (a parent that is a file, no right to
    make or write it)."""
    folder = Path(folder)
    for q in (folder, *folder.parents):
        if q.exists():
            if not q.is_dir():
                raise ConfigError(f"{name}: {q} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{name}: cannot make the folder {folder}: "
                          f"{exc.strerror or exc}") from None
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"{name}: the folder {folder} is not writable")
    return folder


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Rename a finished temporary file over ``path``, with the mode of any other output
    (``mkstemp`` makes files private; outputs are not: 0666 less the umask)."""
    os.chmod(tmp, 0o666 & ~_UMASK)
    os.replace(tmp, path)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def save_npz_atomic(path: str | os.PathLike, **arrays: Any) -> None:
    """``numpy.savez_compressed`` to ``path``, atomically."""
    import numpy as np

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_bytes_atomic(path, buf.getvalue())


def write_csv_atomic(path: str | os.PathLike, header: tuple | list, rows: list) -> None:
    """Write a CSV table (header row, then ``rows``) atomically."""
    import csv

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    write_text_atomic(path, buf.getvalue())


def write_toml_atomic(path: str | os.PathLike, data: dict) -> None:
    """Write a mapping as TOML, atomically."""
    import tomli_w

    write_text_atomic(path, tomli_w.dumps(data))


def read_toml(path: str | os.PathLike) -> dict:
    """Read a TOML file; a missing or malformed file raises :class:`ConfigError` naming it."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
