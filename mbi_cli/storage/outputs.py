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
- **Written as claimed**: while :func:`claim_outputs` holds an output, each write checks that
  the path is still what it was when the command started: a path that was absent is absent
  or the file this process wrote there (a file that appeared meanwhile is not replaced
  without ``overwrite``; a symlink that appeared is never written through: its target may be
  anyone's file); a path that was a symlink still points to the same file.
- **Space checked up front** (:func:`check_space`): a command that can estimate its outputs
  (``imitate``: the planned episodes' run log, the inverse model at its memory bound) is
  refused before it starts when the free space or the file-size limit is below that; the
  write itself checks the free space again (above), since others may fill the disk meanwhile.
- **Rescued when they cannot be written** (:func:`save_rescued`, for what cannot be redone,
  e.g. a run's inverse model and log): each output gets its own attempt, and one that cannot
  be written where asked goes to the first of :func:`rescue_paths` that takes it; the
  caller's message says where each output went (:func:`describe_saved`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from mbi_cli import signals
from mbi_cli.errors import OutputError

__all__ = [
    "Saved",
    "check_folder",
    "check_output",
    "check_space",
    "claim_outputs",
    "describe_saved",
    "lock_output",
    "rescue_paths",
    "save_rescued",
    "write_atomic",
]

#: Free space kept beyond a file's own size before writing it, bytes.
_SPARE_BYTES = 64 * 1024

#: Locks held by this process: resolved output path -> lock file descriptor.
_held: dict[Path, int] = {}


@dataclass
class _Claim:
    """What an output path was when :func:`claim_outputs` took it."""

    link: Path | None  # the file a symlink there pointed to; None: no symlink
    overwrite: bool
    ours: tuple[int, int] | None  # (st_dev, st_ino) of the file there, or that we wrote last


#: Outputs claimed by this process: absolute path (links not followed) -> its claim.
_claims: dict[Path, _Claim] = {}


def _abs(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(path))


def _resolved(path: str | os.PathLike) -> Path:
    """The file that is really written: a symlink's target (links stay links); for a
    claimed output, the file it was claimed as (never a link that appeared since)."""
    p = _abs(path)
    claim = _claims.get(p)
    if claim is not None:
        return claim.link if claim.link is not None else p
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def _check_claim(path: str | os.PathLike, what: str) -> None:
    """Raise OutputError when a claimed output is no longer what it was claimed as."""
    p = _abs(path)
    claim = _claims.get(p)
    if claim is None:
        return
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        st = None
    except OSError:
        return  # check_output says why it cannot be written
    is_link = st is not None and stat.S_ISLNK(st.st_mode)
    if claim.link is not None:
        if not is_link or Path(os.path.realpath(p)) != claim.link:
            raise OutputError(
                f"{path}: the {what} output was a symlink to {claim.link} when the command "
                "started and is not now; mbi does not write through what replaced it"
            )
        return
    if is_link:
        try:
            to = f" (to {os.readlink(p)})"
        except OSError:
            to = ""
        raise OutputError(
            f"{path}: a symlink{to} appeared at the {what} output while the command ran; mbi "
            "does not write through a link that was not there when it started"
        )
    if (
        st is not None
        and stat.S_ISREG(st.st_mode)
        and not claim.overwrite
        and (st.st_dev, st.st_ino) != claim.ours
    ):
        raise OutputError(
            f"{path}: a file appeared at the {what} output while the command ran; it is not "
            "replaced without --force (overwrite=True in the library)"
        )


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
    _check_claim(path, what)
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
        for path in outputs.values():
            p = _abs(path)
            if p in _claims:  # claimed by an enclosing command: what it was then counts
                continue
            _claims[p] = _claim_of(p, overwrite)
            stack.callback(_claims.pop, p, None)
        yield resolved


def _claim_of(p: Path, overwrite: bool) -> _Claim:
    try:
        st = os.lstat(p)
    except OSError:
        return _Claim(None, overwrite, None)
    if stat.S_ISLNK(st.st_mode):
        return _Claim(Path(os.path.realpath(p)), overwrite, None)
    return _Claim(None, overwrite, (st.st_dev, st.st_ino))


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
                st = os.fstat(fd)
            finally:
                os.close(fd)
            _check_claim(path, what)  # the last moment: a link planted meanwhile is refused
            os.replace(tmp, target)  # a claimed path: rename replaces a link, never its target
            tmp = None
            claim = _claims.get(_abs(path))
            if claim is not None and claim.link is None:
                claim.ours = (st.st_dev, st.st_ino)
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


def replace_folder(
    path: str | os.PathLike,
    build: Callable[[Path], None],
    what: str,
    *,
    overwrite: bool,
    replaceable: Callable[[Path], bool],
    kind: str,
) -> Path:
    """Write a folder output (a dataset) whole: built beside ``path``, then renamed into place.

    Parameters
    ----------
    path : the folder to write
    build : writes the new folder's content into the (new, empty) folder it is given
    what : the output's name in messages, e.g. ``"exported LeRobot dataset"``
    overwrite : False refuses an existing ``path`` (the command line's default)
    replaceable : whether an existing ``path`` is one of these outputs (anything else, e.g. a
        user's other folder or a symlink, is never replaced)
    kind : what ``replaceable`` recognises, for the message, e.g. ``"a LeRobot dataset
        (meta/info.json)"``

    Returns
    -------
    Path
        ``path``, now holding what ``build`` wrote; on any failure the previous folder is
        unchanged and nothing of the new one is left.

    Raises
    ------
    OutputError
        ``path`` exists and may not be replaced, or it cannot be written.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"{target}: cannot make its folder for the {what} ({_why(exc)})"
        ) from None
    with lock_output(target, what):
        if target.exists() or target.is_symlink():
            if not overwrite:
                raise OutputError(
                    f"{target} ({what}): exists already; choose another path, or replace it "
                    "with --force (overwrite=True in the library)"
                )
            if target.is_symlink() or not replaceable(target):
                raise OutputError(
                    f"{target}: exists and is not {kind}; mbi replaces only that, never "
                    "another folder or file"
                )
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            tmp.mkdir(parents=True)
            build(tmp)
            with signals.held():
                if target.exists():
                    old = target.with_name(f".{target.name}.{os.getpid()}.old")
                    os.replace(target, old)
                    try:
                        os.replace(tmp, target)
                    except OSError:  # the previous folder back where it was
                        os.replace(old, target)
                        raise
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.replace(tmp, target)
        except OSError as exc:
            raise OutputError(f"{target}: cannot write the {what} ({_why(exc)})") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return target


# -- space up front, rescue at the end --------------------------------------------------------


def check_space(needs: Mapping[str, tuple[str | os.PathLike, int]], why: str = "") -> None:
    """Refuse before a command starts when its outputs will not fit where they go.

    Parameters
    ----------
    needs : what -> (output path, estimated bytes); outputs on one file system add up
    why : what the estimate is of, for the message (e.g. "the planned 375 episodes")

    Raises
    ------
    OutputError
        The free space of a file system, or the file-size limit of this process (``ulimit
        -f``), is below the estimate; the message names the paths, the sizes and what to do.
    """
    by_fs: dict[int, list[tuple[str, Path, int]]] = {}
    for what, (path, size) in needs.items():
        target = _resolved(path)
        try:
            dev = os.stat(target.parent).st_dev
        except OSError:
            continue  # check_output reports an unusable folder
        by_fs.setdefault(dev, []).append((what, target, int(size)))
    for items in by_fs.values():
        folder = items[0][1].parent
        try:
            vfs = os.statvfs(folder)
        except OSError:
            continue
        free = vfs.f_bavail * vfs.f_frsize
        need = sum(size for _, _, size in items) + _SPARE_BYTES
        if free < need:
            names = " and ".join(f"the {what} ({_mib(size)})" for what, _, size in items)
            raise OutputError(
                f"{folder}: not enough disk space for {names}{why}: about {_mib(need)} needed, "
                f"{_mib(free)} free; free some space, write elsewhere or plan a shorter run"
            )
    limit = _file_size_limit()
    for items in by_fs.values():
        for what, target, size in items:
            if limit is not None and size > limit:
                raise OutputError(
                    f"{target}: the {what} will be about {_mib(size)}{why}, over this "
                    f"process's file-size limit of {_mib(limit)} (ulimit -f); raise the limit "
                    "or plan a shorter run"
                )


def _mib(n: int) -> str:
    return f"{n / 2**20:.2f} MiB" if n < 2**30 else f"{n / 2**30:.2f} GiB"


def _file_size_limit() -> int | None:
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    except (ImportError, OSError, ValueError):
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


@dataclass
class Saved:
    """Where one output went (see :func:`save_rescued`).

    Attributes
    ----------
    what : what the output is ("inverse model", ...)
    asked : the path it was to be written to
    path : where it was written: ``asked``, a rescue path, or None (nowhere: it is lost)
    error : why it is not at ``asked`` (None when it is)
    tried : the rescue paths that failed too, each with why
    """

    what: str
    asked: Path
    path: Path | None
    error: str | None = None
    tried: list[str] = field(default_factory=list)

    @property
    def as_asked(self) -> bool:
        """Written where asked."""
        return self.error is None


def rescue_paths(path: str | os.PathLike, stamp: str) -> Iterator[Path]:
    """Where an output that cannot be written at ``path`` goes instead, in order.

    1. beside it, as ``NAME.rescued-STAMP.SUFFIX`` (the folder may still take a file: the
       output itself turned into a folder, got a second hard link, a symlink);
    2. ``$XDG_STATE_HOME/mbi/rescued/STAMP/NAME`` (default ``~/.local/state``), on another
       file system than the output, often;
    3. a new private folder ``mbi-rescued-STAMP-*`` in the temporary folder.

    A name taken already gets a ``-1``, ``-2``, ... before its suffix.
    """
    p = Path(path)
    yield _untaken(p.parent, f"{p.stem}.rescued-{stamp}", p.suffix)
    state = os.environ.get("XDG_STATE_HOME", "")
    if not os.path.isabs(state):  # the XDG spec: a relative path is ignored
        try:
            state = str(Path.home() / ".local" / "state")
        except (RuntimeError, KeyError):
            state = ""
    if state:
        yield _untaken(Path(state) / "mbi" / "rescued" / stamp, p.stem, p.suffix)
    yield Path(tempfile.mkdtemp(prefix=f"mbi-rescued-{stamp}-")) / p.name


def _untaken(folder: Path, stem: str, suffix: str) -> Path:
    candidate, i = folder / f"{stem}{suffix}", 1
    while os.path.lexists(candidate):
        candidate, i = folder / f"{stem}-{i}{suffix}", i + 1
    return candidate


def save_rescued(
    what: str,
    path: str | os.PathLike,
    write: Callable[[Path], object],
    stamp: str | None = None,
) -> Saved:
    """Write one output with ``write(path)``; if that fails, with ``write(rescue)`` at the
    first of :func:`rescue_paths` that takes it (a new file there, claimed: never replacing
    one, never through a link). Never raises for an output that could not be written: the
    returned :class:`Saved` says where it went, or that it went nowhere.

    Parameters
    ----------
    what : what the output is, for messages
    path : where it is asked to go
    write : writes the complete output to the path given (raising OutputError on failure)
    stamp : names the rescue files and folder (default: the local time, YYYYmmdd-HHMMSS);
        give the outputs of one command the same stamp, so that they land together
    """
    asked = Path(path)
    try:
        write(asked)
        return Saved(what, asked, asked)
    except OutputError as exc:
        error = str(exc)
    stamp = stamp or time.strftime("%Y%m%d-%H%M%S")
    tried: list[str] = []
    candidates = rescue_paths(asked, stamp)
    while True:
        try:
            candidate = next(candidates)
        except StopIteration:
            break
        except OSError as exc:  # the temporary folder cannot be made
            tried.append(f"a temporary folder: {_why(exc)}")
            break
        try:
            with claim_outputs({what: candidate}, overwrite=False):
                write(candidate)
        except OutputError as exc:
            tried.append(str(exc))
            continue
        return Saved(what, asked, candidate, error, tried)
    return Saved(what, asked, None, error, tried)


def describe_saved(saved: list[Saved]) -> str:
    """One sentence: where each output went ("the run log was saved to ..., the inverse
    model could not be written to ... (why) and was saved to ... instead")."""
    parts = []
    for s in saved:
        error = s.error or ""
        if error.startswith(f"{s.asked}: "):  # the path is said once
            error = error[len(f"{s.asked}: ") :]
        if s.as_asked:
            parts.append(f"the {s.what} was saved to {s.asked}")
        elif s.path is not None:
            parts.append(
                f"the {s.what} could not be written to {s.asked} ({error}) and was saved "
                f"to {s.path} instead"
            )
        else:
            also = f"; nor anywhere else: {'; '.join(s.tried)}" if s.tried else ""
            parts.append(
                f"the {s.what} could not be written to {s.asked} ({error}{also}): it is LOST"
            )
    return "; ".join(parts)
