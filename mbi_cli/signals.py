"""What Ctrl-C (SIGINT), SIGTERM and the other signals that end a process do, in one place.

A signal must stop mbi promptly, never lose or damage what was already saved, and never be
swallowed. What "stop" means depends on what the process is doing, so code declares it with
one of three blocks (a stack: the innermost block decides):

- :func:`checkpointed` — the control loop: the signal is noted, and :func:`check` (called at
  the top of every step) raises ``KeyboardInterrupt`` there, never in the middle of a model's
  bookkeeping (a sample half inserted would be saved as a damaged memory); the loop catches
  it and saves what it has.
- :func:`interruptible` — waits that are safe to abandon anywhere (hand recording, a prompt):
  the signal raises ``KeyboardInterrupt`` where the main thread is.
- :func:`held` — saving a file: the signal is recorded and delivered when the block ends, so
  a file is never cut in half and the rename over the old file always completes.
- :func:`no_raise` — foreign code that swallows exceptions raised inside its callbacks
  (numba's JIT warm-up calls back into Python through ctypes, and a ``KeyboardInterrupt``
  raised there is printed and ignored): the signal is never raised into it.

Outside those blocks, after :func:`install` (the ``mbi`` command calls it on its first
line), a signal ends the process at once: at such a moment every file already written is
complete and nothing else is worth saving. Registered cleanups (:func:`on_exit`: send zero
volts to a rig, restore the terminal's cursor, release the outputs' locks) run first.

Which signals: SIGINT and SIGTERM always; SIGHUP (a closed terminal or SSH session),
SIGQUIT, SIGUSR1, SIGUSR2 and SIGALRM too, whenever their disposition is the default one
(they would end the process with no cleanup at all) -- one the program ignores (``nohup``
ignores SIGHUP) or handles itself is left alone. They all act alike; only the exit code of
the command differs (:func:`exit_code`): 130 for SIGINT and SIGTERM (as before), 128 + the
signal's number for the others (SIGHUP 129, SIGQUIT 131, SIGUSR1 138, SIGUSR2 140, SIGALRM
142), the shell's convention. :func:`install` also ignores SIGXFSZ: a write over a file-size
limit (``ulimit -f``) then fails with an error mbi reports and recovers from, instead of
killing the process in the middle of saving a run.

Without :func:`install` (mbi used as a library) nothing changes outside the blocks: Python's
own handlers apply. Inside :func:`interruptible` and :func:`checkpointed`, SIGTERM (and the
others above, where their disposition is the default) acts like SIGINT; inside
:func:`no_raise` signals are held as in :func:`held` (ending the caller's process is not a
library's business). Only the main thread can handle signals: in other
threads the blocks do nothing.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterator

__all__ = [
    "EXIT_INTERRUPTED",
    "always_on_exit",
    "check",
    "checkpointed",
    "exit_code",
    "held",
    "install",
    "installed",
    "interruptible",
    "no_raise",
    "on_exit",
    "stopped_by",
]

#: Exit code of a command stopped by SIGINT or SIGTERM (128 + SIGINT, the shell convention).
EXIT_INTERRUPTED = 130

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Handled like SIGTERM where their disposition is the default (which ends the process).
_EXTRA = tuple(
    getattr(signal, name)
    for name in ("SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM")
    if hasattr(signal, name)
)
_RAISE, _HOLD, _FLAG, _EXIT = "raise", "hold", "flag", "exit"

_modes: list[str] = []
_pending: list[list[int]] = []
_cleanups: list[Callable[[], object]] = []
_installed = False
_first: list[int] = []  # the first signal handled in this process


def exit_code(signum: int | None = None) -> int:
    """Exit code of a command stopped by ``signum`` (default: the first signal this process
    handled): 130 for SIGINT and SIGTERM (and when none was), 128 + ``signum`` otherwise."""
    if signum is None:
        signum = _first[0] if _first else signal.SIGINT
    return EXIT_INTERRUPTED if signum in _SIGNALS else 128 + int(signum)


def stopped_by() -> int | None:
    """The first signal handled in this process (None: none yet)."""
    return _first[0] if _first else None


def _ours() -> tuple[int, ...]:
    """The signals handled now: SIGINT, SIGTERM and the others still at their default."""
    extra = []
    for sig in _EXTRA:
        with contextlib.suppress(ValueError, OSError):
            if signal.getsignal(sig) in (signal.SIG_DFL, _handler):
                extra.append(sig)
    return (*_SIGNALS, *extra)


def installed() -> bool:
    """True once :func:`install` ran in this process (the ``mbi`` command)."""
    return _installed


def install() -> None:
    """Handle the signals as this module says, from now on (main thread only)."""
    global _installed
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in _ours():
        signal.signal(sig, _handler)
    xfsz = getattr(signal, "SIGXFSZ", None)
    if xfsz is not None and signal.getsignal(xfsz) == signal.SIG_DFL:
        signal.signal(xfsz, signal.SIG_IGN)  # EFBIG instead: reported, the run rescued
    _installed = True


def _base_mode() -> str:
    return _EXIT if _installed else _RAISE


def _handler(signum: int, frame: object) -> None:
    if not _first:
        _first.append(signum)
    mode = _modes[-1] if _modes else _base_mode()
    if mode in (_HOLD, _FLAG):
        _pending[-1].append(signum)
    elif mode == _RAISE:
        raise KeyboardInterrupt
    else:
        _exit_now(signum)


def _exit_now(signum: int) -> None:
    for fn in reversed(_cleanups):
        try:
            fn()
        except BaseException:  # noqa: BLE001 - best effort: nothing may stop the exit
            pass
    name = signal.Signals(signum).name
    with contextlib.suppress(OSError):
        os.write(2, f"\nmbi: stopped by {name}; files already written are complete\n".encode())
    os._exit(exit_code(signum))


@contextlib.contextmanager
def _mode(mode: str) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = None
    if not _installed:  # library use: our handler only within the block
        old = {sig: signal.getsignal(sig) for sig in _ours()}
        for sig in old:
            signal.signal(sig, _handler)
    _modes.append(mode)
    try:
        yield
    finally:
        _modes.pop()
        if old is not None:
            for sig, h in old.items():
                signal.signal(sig, h)


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within the block the signals raise ``KeyboardInterrupt`` (the loop saves)."""
    with _mode(_RAISE):
        yield


@contextlib.contextmanager
def held(redeliver: bool = True) -> Iterator[list[int]]:
    """Hold the signals for the block; yield the list of those that arrived.

    Parameters
    ----------
    redeliver : bool
        When the block ends, act on the first held signal as the enclosing block would
        (raise, exit, or keep holding). False: the caller looks at the list and decides.
    """
    pending: list[int] = []
    _pending.append(pending)
    try:
        with _mode(_HOLD):
            yield pending
    finally:
        _pending.pop()
    if pending and redeliver and threading.current_thread() is threading.main_thread():
        _redeliver(pending[0])


def _redeliver(signum: int) -> None:
    mode = _modes[-1] if _modes else _base_mode()
    if mode in (_HOLD, _FLAG):
        _pending[-1].append(signum)
    elif mode == _RAISE:
        raise KeyboardInterrupt
    elif _installed:
        _exit_now(signum)
    else:  # library use, no block: what Python would have done
        signal.raise_signal(signum)


@contextlib.contextmanager
def checkpointed() -> Iterator[list[int]]:
    """Note the signals for the block; :func:`check` raises at the safe points.

    Yields the list of signals that arrived: a signal after the last check (the loop
    finished meanwhile) is still in it, so the caller can report the run as interrupted.
    """
    pending: list[int] = []
    _pending.append(pending)
    try:
        with _mode(_FLAG):
            yield pending
    finally:
        _pending.pop()


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a signal arrived in the enclosing :func:`checkpointed`
    block (cheap: call it every control step)."""
    # also one held by an enclosing block (it arrived just before this block began)
    if _modes and _modes[-1] == _FLAG and any(_pending):
        raise KeyboardInterrupt


@contextlib.contextmanager
def no_raise() -> Iterator[list[int]]:
    """Run code that must not see ``KeyboardInterrupt`` (it would swallow it).

    For the ``mbi`` command a signal then ends the process at once (:func:`exit_code`); for
    library use it is held, and the yielded list tells the caller it arrived.
    """
    if _installed:
        with _mode(_EXIT):
            yield []
    else:
        with held(redeliver=False) as pending:
            yield pending


@contextlib.contextmanager
def on_exit(fn: Callable[[], object]) -> Iterator[None]:
    """Run ``fn`` if a signal ends the process within the block (e.g. send zero volts)."""
    _cleanups.append(fn)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            _cleanups.remove(fn)


def always_on_exit(fn: Callable[[], object]) -> None:
    """Run ``fn`` whenever a signal ends the process (run first: it is the outermost)."""
    if fn not in _cleanups:
        _cleanups.insert(0, fn)
