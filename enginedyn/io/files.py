"""Atomic file writing (write to a temporary file beside the target, then rename), reading a
result file with one-line errors, and the lock of a batch's output directory."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import socket
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import InputError


def atomic_write(path: str | Path, write: Callable[[io.BufferedWriter], None]) -> Path:
    """Call ``write(fh)`` on a temporary binary file and rename it to ``path`` when complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A unique temporary file name beside ``path``, with its suffix, for a writer that takes a file
    name (e.g. asammdf); renamed to ``path`` when the block completes, removed if it fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def to_jsonable(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays to Python, non-finite floats to ``None``."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | Path, data: Any) -> Path:
    return write_text(path, json.dumps(to_jsonable(data), indent=2) + "\n")


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    return atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))


def write_csv(path: str | Path, columns: dict[str, np.ndarray], comments: list[str] | None = None) -> Path:
    """Columns of equal length as CSV with a header row (full double precision), after ``# comment`` lines."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names]) if names else np.empty((0, 0))

    def write(fh):
        fh.write("".join(f"# {line}\n" for line in comments or []).encode())
        fh.write((",".join(names) + "\n").encode())
        np.savetxt(fh, data, delimiter=",", fmt="%.10g")

    return atomic_write(path, write)


#: What reading a truncated, foreign or corrupted result file raises (JSON, NPZ, Parquet, CSV).
READ_ERRORS = (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError, EOFError, zipfile.BadZipFile)


@contextlib.contextmanager
def reading(path: str | Path, kind: str) -> Iterator[None]:
    """Turn a failure to read the ``kind`` file ``path`` (truncated, or written by something else)
    into one :class:`InputError` naming the file; an InputError passes unchanged."""
    try:
        yield
    except InputError:
        raise
    except FileNotFoundError as exc:
        raise InputError(f"{path}: no such file{'' if exc.filename in (None, str(path)) else f' ({exc.filename})'}") from None
    except READ_ERRORS as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else "unreadable"
        raise InputError(f"{path}: not a readable {kind}, truncated or written by something else "
                         f"({exc.__class__.__name__}: {reason})") from None


LOCK_NAME = ".enginedyn.lock"


class BatchLockWarning(UserWarning):
    """A batch took over the lock of an output directory whose owner is no longer running."""


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


@contextlib.contextmanager
def batch_lock(directory: str | Path) -> Iterator[Path]:
    """Hold ``directory/.enginedyn.lock`` (this process's pid and host) while a batch writes there.

    A lock held by a running process (on this host) is an :class:`InputError`; one whose process
    has ended, or that cannot be read, is taken over with a :class:`BatchLockWarning`. The lock is
    removed at the end of the block if it is still this process's.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    lock = directory / LOCK_NAME
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                owner = json.loads(lock.read_text())
                pid, host = int(owner["pid"]), str(owner["host"])
            except FileNotFoundError:
                continue  # released meanwhile: try again
            except (OSError, ValueError, KeyError, TypeError):
                pid, host = None, me["host"]
            if pid is not None and (host != me["host"] or _running(pid)):
                where = f"pid {pid}" + ("" if host == me["host"] else f" on {host}")
                raise InputError(f"{directory}: another batch ({where}) is writing here; wait for it to end, or "
                                 f"remove {lock} if it is not running") from None
            warnings.warn(f"{directory}: taking over the lock of a batch that is no longer running "
                          f"({'unreadable lock' if pid is None else f'pid {pid}'})", BatchLockWarning, stacklevel=3)
            write_json(lock, me)  # atomic: a reader sees the old owner or this one
            if json.loads(lock.read_text()) != me:  # another batch took it over at the same time
                raise InputError(f"{directory}: another batch took over the lock {lock} at the same time")
            break
        with os.fdopen(fd, "w") as fh:
            fh.write(json.dumps(me) + "\n")
        break
    else:
        raise InputError(f"{directory}: cannot take the lock {lock}")
    try:
        yield lock
    finally:
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            if json.loads(lock.read_text())["pid"] == me["pid"]:
                lock.unlink()
