"""Files a run writes: atomic writes, and an output folder that a run owns.

Atomic writes (:func:`write_text`, :func:`write_bytes`, :func:`atomic_path`) go to a
temporary file in the target's own folder, are flushed to disk (``fsync``) and renamed over
the target (``os.replace``, atomic on POSIX and Windows), and the folder entry is flushed:
a reader sees the previous file or the new one, never a part. A failure (disk full, a file
size limit, permissions, a writer that raises) removes the temporary file, leaves the
previous file as it was, and raises :class:`OutputError` naming the file and the cause.

:class:`OutputFolder` is what a run holds on its output folder:

- checks that the path is a folder (or can be made one), that it is writable, and that a
  sub-folder it is asked for (``samples/``) is not a link out of it;
- a lock file, ``.robustmbs.lock`` (JSON: PID, host, start time, run id), created
  exclusively: a second run into a folder in use is refused with a message that says which
  run holds it; a lock whose process is gone (same host, dead PID) is stale and taken over;
- a manifest, ``.robustmbs-manifest.json``, of the files the run wrote through it, so that
  a later run deletes only those (:meth:`OutputFolder.remove_written`), never a user's file.

This module is below every layer (it imports only :mod:`robustmbs.errors`); the library
never prints: what is refused is raised, what is removed or kept is returned.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import socket
import tempfile
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from robustmbs.errors import InputError

__all__ = [
    "LOCK_NAME",
    "MANIFEST_NAME",
    "OutputError",
    "OutputFolder",
    "atomic_path",
    "write_bytes",
    "write_text",
]

LOCK_NAME = ".robustmbs.lock"
MANIFEST_NAME = ".robustmbs-manifest.json"
_MANIFEST_FORMAT = "robustmbs.output-manifest/1"


class OutputError(InputError):
    """An output that could not be written, or a folder that cannot be used for output.

    The message names the file or folder and the cause; the previous file, if any, is
    left in place.
    """


def _cause(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        name = errno.errorcode.get(exc.errno, str(exc.errno))
        hint = {
            errno.ENOSPC: "the disk is full",
            errno.EFBIG: "the file exceeds the size limit",
            errno.EACCES: "permission denied",
            errno.EPERM: "operation not permitted",
            errno.EROFS: "the file system is read-only",
            errno.EDQUOT: "the disk quota is exceeded",
        }.get(exc.errno, exc.strerror or str(exc))
        return f"{hint} ({name})"
    return f"{type(exc).__name__}: {exc}"


def _fsync_dir(folder: Path) -> None:
    """Flush a folder's entries (a rename) to disk where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # not every file system or platform syncs folders
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path to hand to a writer that takes a path; renamed over ``path`` on success.

    The temporary file is in ``path``'s folder, hidden, with the same suffix (writers such
    as matplotlib's ``savefig`` choose the format by it).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder must exist.

    Yields
    ------
    pathlib.Path
        Where the writer writes.

    Raises
    ------
    OutputError
        If the writer or the rename fails (the cause named; ``path`` unchanged).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(folder / "table.csv") as tmp:
    ...     _ = tmp.write_text("a,b\\n1,2\\n")
    >>> (folder / "table.csv").read_text()
    'a,b\\n1,2\\n'
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    tmp = folder / f".{target.name}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp{target.suffix}"
    try:
        yield tmp
        if not tmp.exists():
            raise OutputError(f"could not write {str(target)!r}: the writer produced no file")
        _fsync_file(tmp)
        os.replace(tmp, target)
        _fsync_dir(folder)
    except OutputError:
        raise
    except Exception as exc:
        raise OutputError(
            f"could not write {str(target)!r}: {_cause(exc)}; the previous file, if any, is left as it was"
        ) from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module notes); return the path.

    Raises
    ------
    OutputError
        If it cannot be written (the cause named; the previous file left in place).
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise InputError(f"`data` must be bytes, got {type(data).__name__}")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see the module notes); return the path.

    Raises
    ------
    OutputError
        If it cannot be written (the cause named; the previous file left in place).
    """
    if not isinstance(text, str):
        raise InputError(f"`text` must be a str, got {type(text).__name__}")
    return write_bytes(path, text.encode(encoding))


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    except OSError:
        return True  # cannot tell: assume alive (never take a live run's folder)
    return True


class OutputFolder:
    """A run's hold on its output folder: checks, a lock, and a manifest of what it wrote.

    Parameters
    ----------
    path : str or os.PathLike
        The folder; created (with its parents) if missing.
    run_id : str, optional
        Shown to a second run that is refused (default: a random id).

    Notes
    -----
    Use as a context manager (or :meth:`acquire` / :meth:`release`)::

        with OutputFolder(out) as folder:
            samples = folder.subfolder("samples")
            folder.write_text("summary.json", text)

    The lock is created exclusively with its content complete (a hard link of a written
    temporary file), so that no reader ever sees an empty lock. A lock is stale when it was
    taken on this host by a process that no longer exists; one from another host (a shared
    file system) is never taken over: the message says how to free it.

    Examples
    --------
    >>> import tempfile
    >>> with OutputFolder(tempfile.mkdtemp()) as folder:
    ...     _ = folder.write_text("notes.txt", "hello")
    ...     sorted(folder.written())
    ['notes.txt']
    """

    def __init__(self, path: str | os.PathLike[str], *, run_id: str | None = None) -> None:
        try:
            self.path = Path(path)
        except TypeError:
            raise InputError(f"`out` must be a folder path, got {path!r}") from None
        self.run_id = uuid.uuid4().hex[:12] if run_id is None else str(run_id)
        self._held = False
        self._check_folder()

    # -- checks -------------------------------------------------------------------------
    def _check_folder(self) -> None:
        p = self.path
        if p.exists() and not p.is_dir():
            raise OutputError(f"`out` must be a folder, got the file {str(p)!r}: give a folder path")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"`out` folder {str(p)!r} cannot be created: {_cause(exc)}") from None
        try:
            fd, probe = tempfile.mkstemp(prefix=".robustmbs-probe-", dir=p)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise OutputError(f"`out` folder {str(p)!r} is not writable: {_cause(exc)}") from None

    def subfolder(self, name: str) -> Path:
        """The sub-folder ``name`` (created if missing), refused if it is a file or a link
        that leads out of this folder."""
        if not isinstance(name, str) or not name or Path(name).is_absolute() or ".." in Path(name).parts:
            raise InputError(f"`name` must be a relative folder name inside the output folder, got {name!r}")
        sub = self.path / name
        root = self.path.resolve()
        if sub.is_symlink() or sub.exists():
            real = sub.resolve()
            if real != root and root not in real.parents:
                raise OutputError(
                    f"`out` sub-folder {str(sub)!r} is a link to {str(real)!r}, outside the output "
                    f"folder: remove the link (a run writes and deletes only inside {str(root)!r})")
            if not sub.is_dir():
                raise OutputError(f"`out` sub-folder {str(sub)!r} must be a folder, got a file: move it away")
        try:
            sub.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"`out` sub-folder {str(sub)!r} cannot be created: {_cause(exc)}") from None
        return sub

    # -- the lock -----------------------------------------------------------------------
    @property
    def lock_path(self) -> Path:
        return self.path / LOCK_NAME

    def holder(self) -> dict[str, Any] | None:
        """The lock's content (``pid``, ``host``, ``started``, ``run_id``), None if unlocked,
        ``{}`` if the lock file cannot be read."""
        try:
            text = self.lock_path.read_text("utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError):
            return {}
        try:
            info = json.loads(text)
        except ValueError:
            return {}
        return info if isinstance(info, dict) else {}

    def _stale(self, info: dict[str, Any]) -> bool:
        pid = info.get("pid")
        return (info.get("host") == socket.gethostname() and isinstance(pid, int)
                and pid != os.getpid() and not _pid_alive(pid))

    def acquire(self) -> OutputFolder:
        """Take the lock, or raise OutputError naming the run that holds it.

        A stale lock (its process gone, on this host) is taken over.
        """
        if self._held:
            return self
        self._remove_stale_temporaries()
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "run_id": self.run_id}
        for _ in range(3):  # a stale lock removed, then one more try; races are refused
            if self._create_lock(json.dumps(info)):
                self._held = True
                return self
            held = self.holder()
            if held is None:
                continue  # released between our try and our look
            if held and self._stale(held):
                # move the stale lock aside (atomic) rather than delete it: if another run
                # took it over in between, only one of the renames finds it
                aside = self.path / f"{LOCK_NAME}.stale-{uuid.uuid4().hex[:8]}"
                with contextlib.suppress(FileNotFoundError):
                    os.replace(self.lock_path, aside)
                    aside.unlink(missing_ok=True)
                continue
            raise OutputError(self._in_use(held))
        raise OutputError(self._in_use(self.holder() or {}))

    def _remove_stale_temporaries(self) -> None:
        """Delete the temporary files of atomic writes whose process is gone (a run killed
        mid-write leaves ``.<name>.<pid>.<id>.tmp<suffix>``), in the folder and its immediate
        sub-folders; a live process's are left alone."""
        pattern = re.compile(r"^\..+\.(\d+)\.[0-9a-f]{12}\.tmp[^/]*$")
        for folder in (self.path, *(p for p in self.path.iterdir() if p.is_dir() and not p.is_symlink())):
            for p in folder.iterdir():
                m = pattern.match(p.name)
                if m and p.is_file() and not _pid_alive(int(m.group(1))):
                    with contextlib.suppress(OSError):
                        p.unlink()

    def _in_use(self, held: dict[str, Any]) -> str:
        where = str(self.path)
        if not held:
            return (f"`out` folder {where!r} is locked by a lock file that cannot be read "
                    f"({str(self.lock_path)!r}): if no run uses the folder, delete that file")
        return (f"`out` folder {where!r} is in use by run {held.get('run_id', '?')} (PID "
                f"{held.get('pid', '?')} on host {held.get('host', '?')}, started "
                f"{held.get('started', '?')}): wait for it to finish or use another folder; if "
                f"that run is gone, delete {str(self.lock_path)!r}")

    def _create_lock(self, text: str) -> bool:
        tmp = self.path / f".{LOCK_NAME}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
        try:
            tmp.write_text(text, "utf-8")
            _fsync_file(tmp)
            try:
                os.link(tmp, self.lock_path)  # fails if it exists: exclusive, content complete
            except FileExistsError:
                return False
            except OSError:
                # no hard links on this file system: exclusive creation, then the content
                try:
                    fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
                except FileExistsError:
                    return False
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(text)
            _fsync_dir(self.path)
            return True
        except OSError as exc:
            raise OutputError(f"`out` folder {str(self.path)!r}: cannot create its lock: {_cause(exc)}") from None
        finally:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)

    def release(self) -> None:
        """Remove the lock if this run holds it."""
        if not self._held:
            return
        held = self.holder()
        if held and held.get("pid") == os.getpid() and held.get("run_id") == self.run_id:
            with contextlib.suppress(FileNotFoundError):
                self.lock_path.unlink()
        self._held = False

    def __enter__(self) -> OutputFolder:
        return self.acquire()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()

    # -- the manifest ---------------------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.path / MANIFEST_NAME

    def written(self) -> set[str]:
        """Files (relative paths) that runs wrote through this folder's manifest."""
        try:
            data = json.loads(self.manifest_path.read_text("utf-8"))
        except FileNotFoundError:
            return set()
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise OutputError(
                f"`out` folder's manifest {str(self.manifest_path)!r} cannot be read ({_cause(exc)}): "
                "delete it to start the folder afresh (no file is deleted without it)") from None
        files = data.get("files") if isinstance(data, dict) else None
        if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
            raise OutputError(f"`out` folder's manifest {str(self.manifest_path)!r} is malformed: delete it")
        return set(files)

    def _relative(self, name: str | os.PathLike[str]) -> str:
        rel = Path(name)
        if rel.is_absolute() or ".." in rel.parts or not rel.parts:
            raise InputError(f"`name` must be a relative path inside the output folder, got {str(name)!r}")
        return rel.as_posix()

    def record(self, name: str | os.PathLike[str]) -> None:
        """Add a file (relative path) to the manifest; written atomically."""
        self._require_lock()
        files = self.written() | {self._relative(name)}
        write_text(self.manifest_path, json.dumps({"format": _MANIFEST_FORMAT, "files": sorted(files)}, indent=1))

    def _require_lock(self) -> None:
        if not self._held:
            raise InputError("the output folder must be acquired (`with OutputFolder(...)`) before writing to it")

    def write_text(self, name: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
        """Write ``name`` (relative) atomically and record it in the manifest."""
        return self.write_bytes(name, text.encode(encoding) if isinstance(text, str) else text)

    def write_bytes(self, name: str | os.PathLike[str], data: bytes) -> Path:
        """Write ``name`` (relative) atomically and record it in the manifest."""
        self._require_lock()
        target = self.path / self._relative(name)
        self.record(name)  # first: a file that exists is always in the manifest
        return write_bytes(target, data)

    @contextlib.contextmanager
    def atomic_path(self, name: str | os.PathLike[str]) -> Iterator[Path]:
        """:func:`atomic_path` for ``name`` (relative), recorded in the manifest."""
        self._require_lock()
        target = self.path / self._relative(name)
        self.record(name)
        with atomic_path(target) as tmp:
            yield tmp

    def remove_written(self, under: str | None = None) -> list[str]:
        """Delete the files of the manifest (those under the relative folder ``under``
        only, if given) and return them; any other file is left alone."""
        self._require_lock()
        prefix = None if under is None else self._relative(under).rstrip("/") + "/"
        files = self.written()
        removed = []
        for rel in sorted(files):
            if prefix is not None and not rel.startswith(prefix):
                continue
            target = self.path / rel
            if target.is_symlink() or target.is_file():
                target.unlink()
            removed.append(rel)
        write_text(self.manifest_path, json.dumps(
            {"format": _MANIFEST_FORMAT, "files": sorted(files - set(removed))}, indent=1))
        return removed

    def __repr__(self) -> str:
        return f"OutputFolder({str(self.path)!r}, held={self._held})"
