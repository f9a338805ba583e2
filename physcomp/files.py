"""Files and folders as physcomp writes them: every file through :func:`atomic_output` (a
temporary file in the target folder, fsync, rename), so that a crash never leaves a
half-written file; folders created with their parents; InputError naming the path on failure.

Light (no numpy): the run folder's store and lock use it, and so the command line.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

from physcomp.errors import InputError


def existing_file(path: str | Path) -> Path:
    """``path`` when it is an existing file, else an InputError saying what it is."""
    path = Path(path)
    if path.is_dir():
        raise InputError(path, "is a directory, not a file")
    if not path.is_file():
        raise InputError(path, "no such file")
    return path


def _unwritable(path: Path, exc: OSError) -> InputError:
    return InputError(path, f"cannot write ({exc.strerror or exc})")


def ensure_folder(path: str | Path) -> Path:
    """``path`` as a folder, created with its parents; InputError when that is not possible."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(path, "is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(path, f"cannot create the folder ({exc.strerror or exc})") from None
    return path


@contextlib.contextmanager
def atomic_output(path: str | Path):
    """Yield a temporary path beside ``path`` (same suffix) to write; on success its data are
    flushed to disk (fsync) and it is renamed to ``path``, else it is removed.

    Every file physcomp writes goes through here, so a crash never leaves a half-written
    file under a final name.  The file gets the permissions the umask (or the folder's
    default ACL) gives a new file, as any other program's would (tempfile.mkstemp would
    make it 0600).  An OSError (folder not writable, disk full) is an InputError naming
    ``path``.
    """
    path = Path(path)
    ensure_folder(path.parent)
    try:
        tmp = str(_new_file(path.parent, f".{path.stem}.", path.suffix))
    except OSError as exc:
        raise _unwritable(path, exc) from None
    try:
        yield Path(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        raise _unwritable(path, exc) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _new_file(folder: Path, prefix: str, suffix: str) -> Path:
    """A new empty file of a unique name in ``folder``, mode 0666 less the umask."""
    while True:
        candidate = folder / f"{prefix}{secrets.token_hex(6)}{suffix}"
        try:
            os.close(os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return candidate
        except FileExistsError:
            continue


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through :func:`atomic_output`."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)
