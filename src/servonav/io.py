"""Atomic file output: nothing half-written is ever left where a reader looks."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


def _clean(obj: Any) -> Any:
    """JSON-ready copy: NumPy scalars/arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def current_umask() -> int:
    """The process umask (read without changing it where /proc tells it)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _as_umask_allows(path: Path, folder: bool) -> None:
    """``mkstemp``/``mkdtemp`` create 0600/0700; give the mode a plain create would (umask applied)."""
    os.chmod(path, (0o777 if folder else 0o666) & ~current_umask())


def _tmp_prefix(name: str) -> str:
    """Prefix of our temporaries of ``name``: hidden, carrying the writer's pid (stale when it is dead)."""
    return f".{name}.{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


STALE_UNOWNED_S = 3600.0  # a temporary without a writer pid (older servonav) is stale after this


def clean_stale(path: str | Path) -> list[Path]:
    """Remove the temporaries of ``path`` left by a killed writer (``.NAME.PID.*.tmp`` whose PID is
    dead, ``.NAME.PID.old``; unowned ``.NAME.*.tmp`` older than :data:`STALE_UNOWNED_S`). Returns them."""
    path = Path(path)
    lead = f".{path.name}."
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    now = time.time()
    for e in entries:
        n = e.name
        if not n.startswith(lead) or not (n.endswith(".tmp") or n.endswith(".old")):
            continue
        pid_text = n[len(lead):].split(".", 1)[0]
        try:
            if pid_text.isdigit():
                pid = int(pid_text)
                if _alive(pid) and (pid != os.getpid() or n.endswith(".tmp")):
                    continue  # a live writer's (this process's own .tmp may be another thread's)
            elif now - e.stat(follow_symlinks=False).st_mtime < STALE_UNOWNED_S:
                continue
            p = Path(e.path)
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)
            removed.append(p)
        except OSError:
            continue
    return removed


@contextmanager
def signals_held():
    """SIGINT/SIGTERM held (delivered on exit) around work that must not be split: a few syscalls
    here, the records a command writes once its run has ended (the JSON and the robot log, whole).

    The handlers are swapped for ones that only note the signal, then restored and the signal raised
    again, so the command still stops, after the block. (Blocking the signal instead would hold it
    for this thread only: the kernel hands a process's signal to any thread that does not block it,
    the robot link's and the progress display's included, and Python runs the handler at once.)
    Outside the main thread, where handlers cannot be set, nothing is held."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {s: signal.signal(s, lambda signum, frame: got.append(signum))
           for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(got):
            signal.raise_signal(s)  # now, to the command's own handler


@contextmanager
def _folder_lock(folder: Path):
    """An exclusive advisory lock on ``folder`` itself (no lock file), where the OS has ``flock``."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename (mode as
    the umask gives; a temporary a killed writer left is removed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(path)
    tmp = fd = None
    try:
        with signals_held():  # a signal between the create and the assignment would leave it
            fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path.name), suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            fd = None  # the file owns it now
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        _as_umask_allows(Path(tmp), folder=False)
        os.replace(tmp, path)
    except BaseException:
        if fd is not None:
            os.close(fd)
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, obj: Any) -> Path:
    """Atomically write ``obj`` as indented JSON (NaN/inf become null)."""
    text = json.dumps(_clean(obj), indent=1, allow_nan=False)
    return write_bytes_atomic(path, (text + "\n").encode())


@contextmanager
def atomic_directory(path: str | Path):
    """Yield a temporary directory that replaces ``path`` only if the block completes.

    A crash or kill inside the block leaves ``path`` untouched (old content, or absent), and the next
    write of ``path`` removes what the killed writer left. Concurrent writers of one ``path`` swap
    their folders under a lock on the parent folder, so the last complete one wins and none is half;
    SIGINT/SIGTERM wait for the temporary's creation, the swap and the old folder's removal, so a
    signal leaves no temporary behind either.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(path)
    old = path.with_name(f"{_tmp_prefix(path.name)}old")
    tmp = None
    try:
        with signals_held():  # a signal between the create and the assignment would leave it
            tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(path.name), suffix=".tmp", dir=path.parent))
        _as_umask_allows(tmp, folder=True)
        yield tmp
        with signals_held():  # the swap and the old folder's removal whole; a signal after them
            moved = False
            with _folder_lock(path.parent):
                if path.exists() or path.is_symlink():
                    os.replace(path, old)
                    moved = True
                os.replace(tmp, path)
            if moved:
                shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink(missing_ok=True)
    finally:
        with signals_held():  # the temporary's removal whole
            if tmp is not None and tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
