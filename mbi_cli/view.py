"""A live view of a run in Rerun, and replays of run logs and demonstrations files.

Optional: ``pip install 'mbi-cli[view]'`` (the ``rerun-sdk`` package). Nothing else in mbi
imports Rerun; this module imports it only when a view is opened.

``mbi record|imitate|run --view`` opens a Rerun viewer and streams the run to it;
``--view FILE.rrd`` saves the same recording to a file instead (a headless machine, a test;
open it later with ``rerun FILE.rrd``). ``mbi view FILE.h5`` replays a run log or a
demonstrations file the same way (``--save OUT.rrd`` to a file).

What is logged (entity paths), on the timelines ``time`` (the plant's time, s, with the
episodes one after another), ``step`` (control steps of the run) and ``episode``:

- ``state/<name>``: two series, ``measured`` (the state reached, s_t+1) and ``desired``
  (the reference model's R(s_t)), one entity per state dimension;
- ``input/<name>``: the input applied at the step (after clipping), drawn from the step's
  start, one period before the state it led to;
- ``tracking_error``: the norm of the wrapped error s_t+1 - R(s_t);
- ``memory_size``: the inverse model's memory after the step;
- ``deadline_misses``: steps of the run so far whose compute time exceeded Ts;
- ``link/lost``, ``link/corrupt`` (frames of the run so far) and ``link/rtt_s``: only when
  the plant reports them (a serial link);
- ``world/measured/<part>``, ``world/desired/<part>``: a plant's 3-D view (the arm: its links
  and end effector, from forward kinematics), where its spec has a ``view_3d`` hook;
- ``demos/<name>/demo_<i>``: demonstrations, each on ``time`` from 0 (``world/demos/...``:
  their 3-D paths).

Real time: the control loop only copies each step into a buffer (a few microseconds); a
background thread hands full buffers to Rerun about ten times a second, so the loop never
waits for Rerun (whose own sending runs in its threads too). A viewer closed during a run
stops the view, not the run: the run ends normally and says so in a warning.
"""

from __future__ import annotations

import contextlib
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.errors import InputError, MbiError, OutputError, optional_module

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.imitation.loop import StepDetail
    from mbi_cli.io.demos import DemoSet
    from mbi_cli.io.runs import RunLog

__all__ = ["RunView", "open_view", "require_rerun", "view_file"]

#: The application id of mbi's recordings in Rerun.
APP_ID = "mbi"
#: How often the background thread hands the buffered steps to Rerun, s.
FLUSH_S = 0.1
#: Most steps buffered between two hand-overs (a fast simulation fills it before FLUSH_S).
BATCH_STEPS = 2048
_DEADLINE_MISS = 8  # mbi_cli.core.episode.DEADLINE_MISS, without importing the loop here


class ViewError(MbiError):
    """The view cannot be opened (Rerun missing, no display): a sentence to act on.

    At the command line a usage error (exit 2): the option cannot work here as given."""

    exit_code = 2


def require_rerun() -> Any:
    """The ``rerun`` module, or ViewError naming the extra that installs it."""
    return optional_module("rerun", "the view needs the Rerun SDK", "view", ViewError)


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class _Sink:
    """Where a recording goes: a viewer (``path`` None) or an .rrd file, written to a
    temporary file beside it and renamed over it when closed (as mbi writes every file)."""

    def __init__(self, rec: Any, path: str | os.PathLike | None) -> None:
        self.rec, self.path, self.tmp = rec, None if path is None else Path(path), None
        if self.path is None:
            if not _has_display():
                raise ViewError(
                    "--view: no display to open the Rerun viewer on (DISPLAY is not set); save "
                    "a recording instead, --view FILE.rrd, and open it with 'rerun FILE.rrd'"
                )
            try:
                rec.spawn(connect=True, hide_welcome_screen=True)
            except Exception as exc:  # noqa: BLE001 - the viewer binary is Rerun's, not ours
                raise ViewError(f"--view: cannot start the Rerun viewer: {exc}") from None
            return
        from mbi_cli.storage.outputs import check_output

        target = check_output(self.path, "view recording")
        self.tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        self.target = target
        rec.save(self.tmp)

    def close(self) -> Path | None:
        with contextlib.suppress(Exception):  # a viewer closed by its user: nothing to send
            self.rec.flush()
        self.rec.disconnect()
        if self.tmp is None:
            return None
        try:
            os.replace(self.tmp, self.target)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.unlink(self.tmp)
            raise OutputError(f"{self.path}: cannot write the view recording: {exc}") from None
        return self.path

    def discard(self) -> None:
        with contextlib.suppress(Exception):
            self.rec.disconnect()
        if self.tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.tmp)


@dataclass(frozen=True)
class _Layout:
    """The names and units of what a run logs, and the plant's 3-D view."""

    state_names: tuple[str, ...]
    units: tuple[str, ...]
    periodic: np.ndarray
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    Ts: float
    view_3d: Callable[[np.ndarray], Mapping[str, np.ndarray]] | None = None

    @classmethod
    def of_config(cls, config: Config) -> _Layout:
        s = config.system
        hook = config.plant_spec.view_3d
        return cls(
            tuple(s.state_names), tuple(s.units), np.asarray(s.periodic_mask, dtype=bool),
            tuple(s.input_names), tuple(s.input_units), float(s.Ts),
            None if hook is None else (lambda states: hook(states, config)),
        )  # fmt: skip

    @classmethod
    def of_run(cls, run: RunLog) -> _Layout:
        return cls(
            run.state_names, run.units, np.asarray(run.periodic, dtype=bool), run.input_names,
            run.input_units, run.Ts, _hook_of_stored(run.stored_config),
        )  # fmt: skip

    @classmethod
    def of_demos(cls, ds: DemoSet) -> _Layout:
        def config():
            from mbi_cli.config import config_from_yaml_text
            from mbi_cli.core.registry import stored_config

            if not ds.config_yaml.strip():
                return None
            with stored_config():
                return config_from_yaml_text(ds.config_yaml, source=f"{ds.source} (its config)")

        return cls(ds.state_names, ds.units, np.asarray(ds.periodic, dtype=bool), (), (),
                   ds.Ts, _hook_of_stored(config))  # fmt: skip


def _hook_of_stored(config_of: Callable[[], Config | None]):
    """The 3-D hook of a file's stored config; None when it has none or it does not validate
    here (a replay still shows every time series)."""
    try:
        cfg = config_of()
    except MbiError:
        return None
    if cfg is None or cfg.plant_spec.view_3d is None:
        return None
    hook = cfg.plant_spec.view_3d
    return lambda states: hook(states, cfg)


def _label(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit else name


def _path(*parts: str) -> str:
    rr = require_rerun()
    return "/".join(rr.escape_entity_path_part(p) for p in parts)


class _Writer:
    """Sends blocks of steps to a recording as columns (one call per entity and block)."""

    def __init__(self, rec: Any, layout: _Layout) -> None:
        self.rr = require_rerun()
        self.rec, self.layout = rec, layout
        self.state_paths = [_path("state", n) for n in layout.state_names]
        self.input_paths = [_path("input", n) for n in layout.input_names]
        self._link_declared: set[str] = set()
        self._demo_declared: set[tuple[int, str]] = set()
        self._declare()

    def _declare(self) -> None:
        rr, rec, lay = self.rr, self.rec, self.layout
        for p, u in zip(self.state_paths, lay.units, strict=True):
            names = [_label("measured", u), _label("desired", u)]
            rec.log(p, rr.SeriesLines(names=names, widths=[1.5, 1.0]), static=True)
        for p, n, u in zip(self.input_paths, lay.input_names, lay.input_units, strict=True):
            rec.log(p, rr.SeriesLines(names=[_label(n, u)]), static=True)
        for p, n in (("tracking_error", "|s_t+1 - R(s_t)|"), ("memory_size", "samples"),
                     ("deadline_misses", "steps over Ts")):  # fmt: skip
            rec.log(p, rr.SeriesLines(names=[n]), static=True)

    def _indexes(self, time_s, step, episode) -> list:
        rr = self.rr
        return [
            rr.TimeColumn("time", duration=time_s),
            rr.TimeColumn("step", sequence=step),
            rr.TimeColumn("episode", sequence=episode),
        ]

    def _scalars(self, path: str, idx: list, values: np.ndarray) -> None:
        self.rec.send_columns(path, indexes=idx, columns=self.rr.Scalars.columns(scalars=values))

    def send_steps(self, b: Mapping[str, np.ndarray]) -> None:
        """One block: ``time``, ``step``, ``episode`` (n,), ``state``, ``desired`` (n, d),
        ``u`` (n, m), ``error``, ``memory``, ``misses`` (n,), optional ``lost``, ``corrupt``,
        ``rtt_s`` (n,)."""
        if not len(b["time"]):
            return
        idx = self._indexes(b["time"], b["step"], b["episode"])
        for j, p in enumerate(self.state_paths):
            self._scalars(p, idx, np.stack([b["state"][:, j], b["desired"][:, j]], axis=1))
        if self.input_paths:  # an input acts from its step's start, one period before
            u_idx = self._indexes(b["time"] - self.layout.Ts, b["step"], b["episode"])
            for j, p in enumerate(self.input_paths):
                self._scalars(p, u_idx, b["u"][:, j])
        self._scalars("tracking_error", idx, b["error"])
        self._scalars("memory_size", idx, b["memory"])
        self._scalars("deadline_misses", idx, b["misses"])
        for key in ("lost", "corrupt", "rtt_s"):
            if key in b:
                path = f"link/{key}"
                if path not in self._link_declared:
                    unit = "s" if key == "rtt_s" else "frames"
                    self.rec.log(path, self.rr.SeriesLines(names=[f"{key} ({unit})"]),
                                 static=True)  # fmt: skip
                    self._link_declared.add(path)
                self._scalars(path, idx, b[key])
        if self.layout.view_3d is not None:
            for which in ("measured", "desired"):
                states = b["state"] if which == "measured" else b["desired"]
                self._send_3d(f"world/{which}", idx, self.layout.view_3d(states))

    def _send_3d(self, root: str, idx: list | None, parts: Mapping[str, np.ndarray]) -> None:
        rr = self.rr
        for name, pts in parts.items():
            pts = np.asarray(pts, dtype=float)  # (n, k, 3): k points per row
            n, k = pts.shape[:2]
            path = f"{root}/{name}"
            if idx is None:  # static: one polyline through all rows
                self.rec.log(path, rr.LineStrips3D([pts.reshape(-1, 3)]), static=True)
            elif k == 1:
                cols = rr.Points3D.columns(positions=pts.reshape(n, 3))
                self.rec.send_columns(path, indexes=idx, columns=cols)
            else:
                strips = rr.LineStrips3D.columns(strips=list(pts)).partition([1] * n)
                self.rec.send_columns(path, indexes=idx, columns=strips)

    def send_demo(self, i: int, t: np.ndarray, state: np.ndarray) -> None:
        """Samples of demonstration ``i`` (its own time from 0)."""
        if not len(t):
            return
        idx = [self.rr.TimeColumn("time", duration=np.asarray(t, dtype=float))]
        for j, (n, u) in enumerate(zip(self.layout.state_names, self.layout.units, strict=True)):
            path = _path("demos", n, f"demo_{i}")
            if (i, n) not in self._demo_declared:
                self.rec.log(path, self.rr.SeriesLines(names=[_label(f"demo {i}", u)]),
                             static=True)  # fmt: skip
                self._demo_declared.add((i, n))
            self._scalars(path, idx, np.asarray(state)[:, j])

    def send_demo_path(self, i: int, state: np.ndarray) -> None:
        """Demonstration ``i`` in 3-D (a static path), where the plant has a 3-D view."""
        if self.layout.view_3d is None or not len(state):
            return
        parts = self.layout.view_3d(np.asarray(state, dtype=float))
        self._send_3d(f"world/demos/demo_{i}", None,
                      {k: v for k, v in parts.items() if np.shape(v)[1] == 1})  # fmt: skip


def _wrapped(v: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    return np.where(periodic, (v + np.pi) % (2 * np.pi) - np.pi, v)


class RunView:
    """A Rerun recording of one mbi command: a live run, demonstrations, or replays.

    Use it as the control loop's step callback (``on_step=view.chain(progress)``: it has
    ``wants_detail``, so the loop gives it each step's :class:`~mbi_cli.imitation.loop.
    StepDetail`), then :meth:`close`. The loop's thread only copies the step into a buffer;
    a background thread sends the buffers.

    Open one with :func:`open_view` (the layout of a config, a run log or demonstrations).

    Parameters
    ----------
    layout : names, units and the 3-D hook of what is logged
    path : an .rrd file to save to; None opens a viewer
    name : the recording's name in the viewer
    """

    wants_detail = True

    def __init__(self, layout: _Layout, path: str | os.PathLike | None, name: str = "") -> None:
        rr = require_rerun()
        self.rec = rr.RecordingStream(APP_ID, recording_id=None)
        self.sink = _Sink(self.rec, path)  # may raise: nothing started yet
        if name:
            self.rec.send_recording_name(name)
        self.layout = layout
        self.writer = _Writer(self.rec, layout)
        d, m = len(layout.state_names), len(layout.input_names)
        # one row per step: time, step, episode, state (d), desired (d), u (m), error,
        # memory, misses, lost, corrupt, rtt_s
        self._cols = {"time": 0, "step": 1, "episode": 2}
        c = 3
        for key, w in (("state", d), ("desired", d), ("u", m), ("error", 1), ("memory", 1),
                       ("misses", 1), ("lost", 1), ("corrupt", 1), ("rtt_s", 1)):  # fmt: skip
            self._cols[key] = slice(c, c + w) if key in ("state", "desired", "u") else c
            c += w
        self._width = c
        self._buf = np.empty((BATCH_STEPS, c))
        self._k = 0
        self._steps = 0
        self._misses = self._lost = self._corrupt = 0.0
        self._link = set()  # which link counters the plant reported
        self._episode = -1
        self._offset = self._last_t = 0.0
        self._next_flush = time.monotonic() + FLUSH_S
        self._inner: Callable | None = None
        self._queue: queue.Queue = queue.Queue()
        self._failed: str | None = None
        self.n_steps = 0  #: steps handed to the background thread so far
        self.busy_s = 0.0  #: time the background thread spent sending, s
        self._demo_bufs: dict[int, list] = {}
        self._thread = threading.Thread(target=self._work, name="mbi-view", daemon=True)
        self._thread.start()

    # -- the control loop's side ------------------------------------------------------------

    def chain(self, inner: Callable | None) -> RunView:
        """Also call ``inner(episode, t, error, memory)`` (e.g. a progress bar) each step."""
        self._inner = inner
        return self

    def __call__(
        self, episode: int, t: float, error: float, memory: int, detail: StepDetail | None = None
    ) -> None:
        if self._inner is not None:
            self._inner(episode, t, error, memory)
        if detail is None:
            return
        if episode != self._episode:  # the episodes follow one another on the time line
            self._offset += self._last_t
            self._episode = episode
        self._last_t = t
        info = detail.info
        if detail.flags & _DEADLINE_MISS:
            self._misses += 1
        rtt = np.nan
        if info:
            for key in ("lost", "corrupt"):
                v = info.get(key)
                if v is not None:
                    self._link.add(key)
                    if key == "lost":
                        self._lost += float(v)
                    else:
                        self._corrupt += float(v)
            v = info.get("rtt_s")
            if v is not None:
                self._link.add("rtt_s")
                rtt = float(v)
        row, cols = self._buf[self._k], self._cols
        row[0], row[1], row[2] = self._offset + t, self._steps, episode
        row[cols["state"]] = detail.state
        row[cols["desired"]] = detail.desired
        row[cols["u"]] = detail.u
        row[cols["error"]], row[cols["memory"]], row[cols["misses"]] = error, memory, self._misses
        row[cols["lost"]], row[cols["corrupt"]], row[cols["rtt_s"]] = (
            self._lost, self._corrupt, rtt
        )  # fmt: skip
        self._k += 1
        self._steps += 1
        if self._k == BATCH_STEPS or time.monotonic() >= self._next_flush:
            self._hand_over()

    def _hand_over(self) -> None:
        self._next_flush = time.monotonic() + FLUSH_S
        if not self._k:
            return
        buf, k = self._buf, self._k
        self._buf, self._k = np.empty((BATCH_STEPS, self._width)), 0
        self._queue.put(("steps", buf[:k], frozenset(self._link)))
        self.n_steps += k

    def _block(self, rows: np.ndarray, link: frozenset) -> dict[str, np.ndarray]:
        c = self._cols
        b = {key: rows[:, c[key]] for key in c}
        b["step"] = b["step"].astype(np.int64)
        b["episode"] = b["episode"].astype(np.int64)
        for key in ("lost", "corrupt", "rtt_s"):
            if key not in link:
                del b[key]
        return b

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._failed is not None:
                continue  # the viewer went away: drop the rest, never stop the run
            t0 = time.perf_counter()
            try:
                kind, *args = item
                if kind == "steps":
                    self.writer.send_steps(self._block(*args))
                elif kind == "demo":
                    self.writer.send_demo(*args)
                    self.writer.send_demo_path(args[0], args[2])
                elif kind == "run":
                    _send_run(self.writer, args[0])
            except Exception as exc:  # noqa: BLE001 - a view failure must not end a run
                self._failed = f"{type(exc).__name__}: {exc}"
            self.busy_s += time.perf_counter() - t0

    # -- demonstrations and replays ---------------------------------------------------------

    def log_demos(self, ds: DemoSet) -> None:
        """Every demonstration of ``ds``, each on its own time from 0."""
        for i, d in enumerate(ds.demos):
            self._queue.put(("demo", i, np.asarray(d.t, dtype=float), np.asarray(d.state)))

    def demo_sample(self, i: int, t: float, state: np.ndarray) -> None:
        """One sample of demonstration ``i`` while it is recorded (by hand)."""
        rows = self._demo_bufs.setdefault(i, [])
        rows.append((t, np.array(state, dtype=float)))
        if time.monotonic() >= self._next_flush:
            self.end_demo(i, keep=True)

    def end_demo(self, i: int, keep: bool = False) -> None:
        """Send what is buffered of demonstration ``i``."""
        self._next_flush = time.monotonic() + FLUSH_S
        rows = self._demo_bufs.get(i) or []
        if rows:
            t = np.array([r[0] for r in rows])
            self._queue.put(("demo", i, t, np.stack([r[1] for r in rows])))
            self._demo_bufs[i] = []
        if not keep:
            self._demo_bufs.pop(i, None)

    def log_run(self, run: RunLog) -> None:
        """Every step of a run log, as the live view would have shown them."""
        self.n_steps += run.n_steps
        self._queue.put(("run", run))

    # -- the end ----------------------------------------------------------------------------

    def close(self) -> tuple[Path | None, str | None]:
        """Send what is buffered, wait for it, finish the recording.

        Returns
        -------
        (path, problem)
            The .rrd file written (None for a viewer) and a sentence when the view stopped
            early (e.g. the viewer was closed), else None.
        """
        self._hand_over()
        for i in list(self._demo_bufs):
            self.end_demo(i)
        self._queue.put(None)
        self._thread.join()
        path = self.sink.close()
        problem = None
        if self._failed is not None:
            problem = f"the view stopped during the run ({self._failed}); the run went on"
        return path, problem

    def discard(self) -> None:
        """Stop without finishing the file (a command that failed before its run)."""
        self._queue.put(None)
        self._thread.join()
        self.sink.discard()


def _send_run(writer: _Writer, run: RunLog) -> None:
    periodic = np.asarray(run.periodic, dtype=bool)
    offset, step = 0.0, 0
    misses = lost = corrupt = 0.0
    for ep in run.episodes:
        n = ep.n_steps
        if not n:
            continue
        err = np.linalg.norm(_wrapped(ep.state[1 : n + 1] - ep.desired, periodic), axis=1)
        miss = np.cumsum((ep.flags & _DEADLINE_MISS) != 0) + misses
        b = {
            "time": offset + (np.arange(n) + 1) * run.Ts,
            "step": step + np.arange(n, dtype=np.int64),
            "episode": np.full(n, ep.index, dtype=np.int64),
            "state": ep.state[1 : n + 1],
            "desired": ep.desired,
            "u": ep.u,
            "error": err,
            "memory": ep.memory_size.astype(float),
            "misses": miss.astype(float),
        }
        ex = ep.extras or {}
        if "lost" in ex:
            b["lost"] = lost + np.cumsum(ex["lost"])
            lost = float(b["lost"][-1])
        if "corrupt" in ex:
            b["corrupt"] = corrupt + np.cumsum(ex["corrupt"])
            corrupt = float(b["corrupt"][-1])
        if "rtt_s" in ex:
            b["rtt_s"] = np.asarray(ex["rtt_s"], dtype=float)
        writer.send_steps(b)
        misses = float(miss[-1])
        offset += n * run.Ts
        step += n


def open_view(
    source: Config | RunLog | DemoSet,
    path: str | os.PathLike | None,
    name: str = "",
    *,
    overwrite: bool = True,
) -> RunView:
    """A :class:`RunView` with the layout of a config (a live run), a run log or demos.

    Raises
    ------
    ViewError
        Rerun is not installed, or there is no display for a viewer (``path`` None).
    OutputError
        ``path`` cannot be written, or exists and ``overwrite`` is False.
    """
    from mbi_cli.config import Config
    from mbi_cli.io.demos import DemoSet
    from mbi_cli.io.runs import RunLog

    if path is not None and Path(path).suffix.lower() != ".rrd":
        raise InputError(f"{path}: a Rerun recording is an .rrd file; name it FILE.rrd")
    if path is not None and not overwrite and os.path.lexists(path):
        raise OutputError(
            f"{path} (view recording): exists already; choose another path, or replace it "
            "with --force (overwrite=True in the library)"
        )
    if isinstance(source, Config):
        layout = _Layout.of_config(source)
    elif isinstance(source, RunLog):
        layout = _Layout.of_run(source)
    elif isinstance(source, DemoSet):
        layout = _Layout.of_demos(source)
    else:
        raise InputError(f"open_view: expected a Config, RunLog or DemoSet, got {source!r}")
    return RunView(layout, path, name)


def view_file(
    path: str | os.PathLike, save: str | os.PathLike | None = None, *, overwrite: bool = True
) -> tuple[str, int, Path | None]:
    """Replay a run log or a demonstrations file into Rerun (a viewer, or ``save``: .rrd).

    Returns
    -------
    (kind, n, saved)
        ``"run"`` and its steps, or ``"demos"`` and its demonstrations; the .rrd written.

    Raises
    ------
    DataFormatError
        Not a run log nor a demonstrations file, or damaged (read as every input is).
    """
    from mbi_cli.storage.hdf5 import file_kind, open_mbi

    require_rerun()  # before reading anything: the one missing piece is said first
    with open_mbi(path, ("run", "demos", "reference", "inverse", "llr", "sweep")) as f:
        kind, _ = file_kind(f, path)
    if kind not in ("run", "demos"):
        from mbi_cli.errors import DataFormatError

        raise DataFormatError(
            f"{path}: mbi view replays run logs and demonstrations files, not '{kind}' files"
        )
    if kind == "run":
        from mbi_cli.io.runs import read_run

        run = read_run(path)
        view = open_view(run, save, name=Path(path).name, overwrite=overwrite)
        try:
            view.log_run(run)
        except BaseException:
            view.discard()
            raise
        saved, problem = view.close()
        if problem:
            raise ViewError(problem)
        return "run", run.n_steps, saved
    from mbi_cli.io.demos import read_demos

    ds = read_demos(path)
    view = open_view(ds, save, name=Path(path).name, overwrite=overwrite)
    view.log_demos(ds)
    saved, problem = view.close()
    if problem:
        raise ViewError(problem)
    return "demos", len(ds.demos), saved
