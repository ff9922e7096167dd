"""Atomic file output: a reader never sees a half-written file, and a failed write leaves the old file intact.

A write that the system refuses (read-only, disk full, a file where a folder should be) raises OutputError naming
the path; ``check_writable_folder`` finds that out before any work.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import ConfigError, OutputError


@contextlib.contextmanager
def atomic_paths(*targets: str | os.PathLike) -> Iterator[list[Path]]:
    """Yield temporary paths beside ``targets``; on success rename each onto its target, on error delete them.

    All temporaries are written first and renamed only after the ``with`` body finished, so a failure while
    writing any of several files (e.g. the three CSVs of a recording) replaces none of them. OutputError (naming
    the first target) when the system refuses a write, in the body too (e.g. the disk is full).
    """
    finals = [Path(t) for t in targets]
    temps: list[Path] = []
    try:
        for final in finals:
            final.parent.mkdir(parents=True, exist_ok=True)
            handle, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
            os.close(handle)
            os.chmod(name, 0o666 & ~_umask())  # mkstemp makes owner-only files; give the usual permissions
            temps.append(Path(name))
        yield temps
        for temp, final in zip(temps, finals):
            os.replace(temp, final)
    except OutputError:
        raise
    except OSError as error:
        raise OutputError(f"{finals[0] if finals else '?'}: cannot write: {error.strerror or error}") from error
    finally:
        for temp in temps:
            with contextlib.suppress(FileNotFoundError):
                temp.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_paths(path) as (temp,):
        temp.write_text(text, encoding="utf-8")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_paths(path) as (temp,):
        temp.write_bytes(data)


def check_writable_folder(folder: str | os.PathLike, option: str) -> Path:
    """``folder``, made if missing, once a probe file could be written into it (and removed): ConfigError naming
    ``option`` (e.g. ``--out``) when it is a file, lies under a file, is read-only or its disk is full."""
    path = Path(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path) as probe:
            probe.write(b"\0")
            probe.flush()
    except FileExistsError:
        raise ConfigError(f"{option} {path}: is a file, not a folder") from None
    except NotADirectoryError:
        raise ConfigError(f"{option} {path}: lies under a file, not a folder") from None
    except OSError as error:
        raise ConfigError(f"{option} {path}: cannot write there: {error.strerror or error}") from None
    return path


def check_writable_file(file: str | os.PathLike, option: str) -> Path:
    """``file`` once its folder passed ``check_writable_folder``; ConfigError naming ``option`` when it is a
    folder."""
    path = Path(file)
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder, not a file")
    check_writable_folder(path.parent, option)
    return path
