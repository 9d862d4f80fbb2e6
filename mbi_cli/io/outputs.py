"""Output files: checked before a command starts, locked while it runs, replaced atomically.

What every mbi output gets (models, demonstrations, run logs, plots):

- **Checked up front** (:func:`check_output`): the folder exists or can be made, a file can be
  created in it, and the path is not a folder, a device, a FIFO or a file with several hard
  links (replacing it would split them). A read-only or missing location is found before a
  run starts, not after it.
- **Locked** (:func:`claim_outputs`): an advisory ``fcntl`` lock per output, held from the
  check to the last write, so a second process writing the same file is refused with a
  message instead of one result being lost silently. The lock file ``.NAME.lock`` beside the
  output is removed when the lock is released (one left by a killed process is reused).
- **Replaced atomically** (:func:`write_atomic`): the bytes go to a temporary file in the
  output's own folder, are flushed to disk, and only then renamed over the output; SIGINT and
  SIGTERM are held meanwhile. A failure (disk full, I/O error) removes the temporary file,
  leaves the previous output as it was, and raises :class:`~mbi_cli.errors.OutputError`.
  Temporary files left by a killed process are removed on the next write to the same output.
- **Kept as they were**: a new version keeps the old file's permission bits (and owner, when
  run as root); a symlinked output is written through to its target, so the link stays.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

from mbi_cli import signals
from mbi_cli.errors import OutputError

__all__ = ["check_folder", "check_output", "claim_outputs", "lock_output", "write_atomic"]

#: Free space kept beyond a file's own size before writing it, bytes.
_SPARE_BYTES = 64 * 1024

#: Locks held by this process: resolved output path -> lock file descriptor.
_held: dict[Path, int] = {}


def _resolved(path: str | os.PathLike) -> Path:
    """The file that is really written: a symlink's target (links stay links)."""
    p = Path(path)
    return Path(os.path.realpath(p)) if p.is_symlink() else Path(os.path.abspath(p))


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_output(path: str | os.PathLike, what: str = "output") -> Path:
    """Check that ``path`` can be written as an mbi output; make its folder if missing.

    Parameters
    ----------
    path : the output file (a symlink is followed to its target)
    what : what the file is, for messages ("run log", "inverse model", ...)

    Returns
    -------
    Path
        The absolute path that will be written (the symlink's target for a symlink).

    Raises
    ------
    OutputError
        The path is a folder or a special file, has several hard links, or its folder cannot
        be made or written in; the message names the path and the reason.
    """
    shown = Path(path)
    target = _resolved(path)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{shown}: {what} cannot be written there: {_why(exc)}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{shown}: {what} output is a folder, expected a file path")
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(
                f"{shown}: {what} output is a special file (device, FIFO or socket), expected "
                "a regular file path"
            )
        if st.st_nlink > 1:
            raise OutputError(
                f"{shown}: {what} output has {st.st_nlink} hard links; replacing it would split "
                "them. Write to another path (or remove the other links)"
            )
    folder = target.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"{shown}: cannot make the folder {folder} for the {what}: {_why(exc)}"
        ) from None
    try:  # a real probe: os.access says yes to root on a read-only file system's folders
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{shown}: cannot write the {what} in {folder}: {_why(exc)}") from None
    return target


def _lock_file(target: Path) -> Path:
    return target.parent / f".{target.name}.lock"


def _acquire(target: Path, shown: Path, what: str) -> int:
    lock = _lock_file(target)
    for _ in range(10):  # retry if a releasing process removed the file we opened
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise OutputError(f"{shown}: cannot lock the {what}: {_why(exc)}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            pid = _read_pid(fd)
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                who = f" (pid {pid})" if pid else ""
                raise OutputError(
                    f"{shown}: another mbi process{who} is writing this {what}; wait for it "
                    "to finish or choose another output path"
                ) from None
            raise OutputError(f"{shown}: cannot lock the {what}: {_why(exc)}") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)
    raise OutputError(f"{shown}: cannot lock the {what}: its lock file keeps changing")


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None


def _release(target: Path, fd: int) -> None:
    # unlink while still holding the lock; a process that opened the old file re-checks
    # the inode after locking it and retries (see _acquire)
    with contextlib.suppress(OSError):
        os.unlink(_lock_file(target))
    os.close(fd)


def _release_all() -> None:
    """A signal ends the process: its lock files go with it (the locks die anyway)."""
    for target, fd in list(_held.items()):
        _release(target, fd)
    _held.clear()


signals.always_on_exit(_release_all)


@contextlib.contextmanager
def lock_output(path: str | os.PathLike, what: str = "output") -> Iterator[Path]:
    """Hold the advisory lock of one output for the block (re-entrant within a process).

    Yields the resolved path. Raises OutputError when another process holds it.
    """
    target = _resolved(path)
    if target in _held:
        yield target
        return
    fd = _acquire(target, Path(path), what)
    _held[target] = fd
    try:
        yield target
    finally:
        del _held[target]
        _release(target, fd)


@contextlib.contextmanager
def claim_outputs(
    outputs: Mapping[str, str | os.PathLike], *, overwrite: bool = True
) -> Iterator[dict[str, Path]]:
    """Check and lock every output of a command before it starts; release them at the end.

    Parameters
    ----------
    outputs : what -> path, e.g. ``{"inverse model": "inv.h5", "run log": "run.h5"}``
    overwrite : bool
        False: an output that exists already is refused (the command line's default; its
        ``--force`` sets True).

    Yields
    ------
    dict
        what -> the resolved path that will be written.

    Raises
    ------
    OutputError
        An output cannot be written (see :func:`check_output`), two outputs are the same
        file, or another process is writing one of them.
    """
    resolved: dict[str, Path] = {}
    seen: dict[Path, str] = {}
    for what, path in outputs.items():
        target = check_output(path, what)
        if target in seen:
            raise OutputError(
                f"{path}: given as both the {seen[target]} and the {what}; use two paths"
            )
        seen[target] = what
        resolved[what] = target
    if not overwrite:
        existing = [(w, outputs[w]) for w, t in resolved.items() if os.path.lexists(t)]
        if existing:
            names = ", ".join(f"{p} ({w})" for w, p in existing)
            raise OutputError(
                f"{names}: exists already; choose another path, or replace it with --force "
                "(overwrite=True in the library)"
            )
    with contextlib.ExitStack() as stack:
        for what, path in outputs.items():
            stack.enter_context(lock_output(path, what))
        yield resolved


def _remove_stale_temporaries(target: Path) -> None:
    """Temporary files of this output left by a killed process (we hold its lock)."""
    prefix = f".{target.name}."
    with contextlib.suppress(OSError), os.scandir(target.parent) as entries:
        for e in entries:
            if e.name.startswith(prefix) and e.name.endswith((".tmp", ".probe")):
                with contextlib.suppress(OSError):
                    if e.is_file(follow_symlinks=False):
                        os.unlink(e.path)


def _new_mode(target: Path) -> tuple[int, int | None, int | None]:
    try:
        st = os.stat(target)
        return stat.S_IMODE(st.st_mode), st.st_uid, st.st_gid
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask, None, None


def _write_all(fd: int, data: bytes | memoryview) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def write_atomic(path: str | os.PathLike, data: bytes, what: str = "output") -> Path:
    """Replace the file at ``path`` with ``data``, atomically (see the module docstring).

    Parameters
    ----------
    path : the output (a symlink is written through to its target)
    data : the complete new contents
    what : what the file is, for messages

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    OutputError
        The file could not be written; the previous file is unchanged and no temporary file
        is left behind.
    """
    shown = Path(path)
    target = check_output(path, what)
    with lock_output(path, what), signals.held():
        _remove_stale_temporaries(target)
        folder = target.parent
        try:
            vfs = os.statvfs(folder)
            free = vfs.f_bavail * vfs.f_frsize
        except OSError:
            free = None
        if free is not None and free < len(data) + _SPARE_BYTES:
            raise OutputError(
                f"{shown}: not enough disk space for the {what} ({len(data)} bytes, "
                f"{free} free in {folder}); the previous file is unchanged"
            )
        mode, uid, gid = _new_mode(target)
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
            try:
                _write_all(fd, data)
                os.fchmod(fd, mode)
                if uid is not None and os.geteuid() == 0:
                    with contextlib.suppress(OSError):
                        os.fchown(fd, uid, gid)
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, target)
            tmp = None
            with contextlib.suppress(OSError):  # make the rename itself durable
                dfd = os.open(folder, os.O_RDONLY)
                try:
                    os.fsync(dfd)
                finally:
                    os.close(dfd)
        except OSError as exc:
            raise OutputError(
                f"{shown}: could not write the {what}: {_why(exc)}; the previous file is unchanged"
            ) from None
        finally:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
    return target


def check_folder(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Check that ``path`` is (or can be made) a folder that files can be written in."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{p}: the {what} is a file, expected a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".mbi.", suffix=".probe", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{p}: cannot write the {what}: {_why(exc)}") from None
    return p
