"""Demonstrations from a LeRobot dataset on disk (``mbi import DATASET_FOLDER``).

LeRobot's layout (codebase versions 2.x and 3.0) is a folder with ``meta/info.json`` (``fps``
and ``features``: each feature's dtype, shape and names) and parquet files under ``data/``
(2.x: one file per episode, ``data/chunk-000/episode_000000.parquet``; 3.0: several episodes
per file). Each row is one frame: ``episode_index``, ``frame_index``, ``timestamp`` (s) and
the features, ``observation.state`` a list of floats. Only pyarrow is needed to read it
(``pip install 'mbi-cli[lerobot]'``), never torch or the ``lerobot`` package.

Decisions:

- The states are the ``observation.state`` columns named like the config's
  ``system.state_names`` (the feature's ``names``: a list, or a mapping with one list such as
  ``{"motors": [...]}``); without names, or without all of the config's, the feature must
  have exactly the config's number of entries and they are taken in order (noted).
- One demonstration per episode, frames in ``frame_index`` order, ``t`` = ``timestamp``
  relative to the episode's first frame (``frame_index / fps`` exactly where the float32
  timestamp is that within 0.1 ms, as LeRobot writes it). Recorded at the config's rate
  (``fps`` x ``Ts`` = 1) the frames are kept as they are; at another rate they are resampled
  to ``Ts`` by linear interpolation (periodic states on the unwrapped angle), with a note.
- Nothing else of the dataset is read (actions, images, videos): mbi learns from states.
- Never trust a file: ``info.json`` is read only up to 4 MiB, at most ``MAX_IMPORT_ROWS``
  frames in all, every value finite; a malformed dataset is one line naming the file, the
  episode or frame and what was expected.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.errors import DataFormatError, InputError, optional_module

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.io.demos import DemoSet

#: The feature read as the state.
STATE_FEATURE = "observation.state"
_MAX_INFO_BYTES = 4 << 20


def is_lerobot_dataset(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder in LeRobot's layout (it holds ``meta/info.json``)."""
    p = Path(path)
    return p.is_dir() and (p / "meta" / "info.json").is_file()


def _pyarrow() -> Any:
    return optional_module("pyarrow.parquet", "reading a LeRobot dataset needs pyarrow", "lerobot")


def _info(path: Path) -> dict:
    from mbi_cli.storage.untrusted import check_regular_file

    info_path = path / "meta" / "info.json"
    check_regular_file(info_path)
    if info_path.stat().st_size > _MAX_INFO_BYTES:
        raise DataFormatError(f"{info_path}: larger than 4 MiB; not a LeRobot info.json")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise DataFormatError(f"{info_path}: not readable JSON ({exc})") from None
    if not isinstance(info, dict) or not isinstance(info.get("features"), dict):
        raise DataFormatError(f"{info_path}: expected an object with 'features' (LeRobot)")
    return info


def _state_columns(info: dict, config: Config, where: Path, notes: list[str] | None):
    """Indices into ``observation.state`` of the config's states, in the config's order."""
    feature = info["features"].get(STATE_FEATURE)
    if not isinstance(feature, dict):
        raise DataFormatError(f"{where}: features: no '{STATE_FEATURE}' (mbi imports states)")
    shape = feature.get("shape")
    if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int)):
        raise DataFormatError(
            f"{where}: features.{STATE_FEATURE}.shape: expected [n], got {shape!r}"
        )
    n = shape[0]
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        (names,) = names.values()
    wanted = config.system.state_names
    if isinstance(names, list) and len(names) == n and all(s in names for s in wanted):
        return [names.index(s) for s in wanted]
    if n != len(wanted):
        found = f"names {names}" if isinstance(names, list) else "no names"
        raise DataFormatError(
            f"{where}: features.{STATE_FEATURE} has {n} entries ({found}); the config's "
            f"states are {list(wanted)}: name them alike, or give the config {n} states"
        )
    if notes is not None:
        notes.append(
            f"{where}: {STATE_FEATURE} does not name the config's states; its {n} entries "
            f"taken in order as {', '.join(wanted)}"
        )
    return list(range(n))


def _frames(path: Path, pq: Any, cols: list[int]) -> dict[int, list[tuple[int, float, Any]]]:
    """Every frame's (frame_index, timestamp, state row) by episode, from all parquet files."""
    from mbi_cli.io.importers import common
    from mbi_cli.storage.untrusted import check_regular_file

    data = path / "data"
    files = sorted(  # never through a symlinked folder (a loop would never end)
        Path(root) / name
        for root, _, names in os.walk(data, followlinks=False)
        for name in names
        if name.endswith(".parquet")
    )
    if not files:
        raise DataFormatError(f"{path}: no parquet files under data/ (LeRobot layout)")
    episodes: dict[int, list] = {}
    total = 0
    for f in files:
        check_regular_file(f)  # a FIFO or device would block the reader
        try:  # sizes from the footer first: a small file may inflate to any size
            meta = pq.ParquetFile(f).metadata
            rows = meta.num_rows
            inflated = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        except Exception as exc:  # noqa: BLE001 - pyarrow's errors name the problem
            raise DataFormatError(f"{f}: cannot read it as a LeRobot data file ({exc})") from None
        if total + rows > common.MAX_IMPORT_ROWS or inflated > common.MAX_IMPORT_BYTES:
            raise DataFormatError(
                f"{f}: {rows:_} frames, {inflated / 2**20:.3g} MiB uncompressed: more than mbi "
                f"imports ({common.MAX_IMPORT_ROWS:_} frames in all, "
                f"{common.MAX_IMPORT_BYTES >> 20} MiB a file)"
            )
        try:
            table = pq.read_table(
                f, columns=["episode_index", "frame_index", "timestamp", STATE_FEATURE]
            )
        except Exception as exc:  # noqa: BLE001 - pyarrow's errors name the problem
            raise DataFormatError(f"{f}: cannot read it as a LeRobot data file ({exc})") from None
        total += table.num_rows
        ep = table.column("episode_index").to_numpy()
        frame = table.column("frame_index").to_numpy()
        stamp = table.column("timestamp").to_numpy().astype(float)
        try:
            state = np.array(table.column(STATE_FEATURE).to_pylist(), dtype=float)
        except (TypeError, ValueError):
            raise DataFormatError(f"{f}: {STATE_FEATURE}: expected lists of numbers") from None
        if state.ndim != 2 or state.shape[1] <= max(cols):
            raise DataFormatError(
                f"{f}: {STATE_FEATURE}: expected rows of {max(cols) + 1}+ numbers, got "
                f"shape {state.shape}"
            )
        bad = ~np.isfinite(state[:, cols]).all(axis=1) | ~np.isfinite(stamp)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataFormatError(
                f"{f}: episode {int(ep[i])}, frame {int(frame[i])}: a value that is not finite"
            )
        for e, k, t, s in zip(ep.tolist(), frame.tolist(), stamp, state[:, cols], strict=True):
            episodes.setdefault(int(e), []).append((int(k), float(t), s))
    return episodes


def read_lerobot(path: str | os.PathLike, config: Config, notes: list[str] | None) -> DemoSet:
    """The demonstrations of a LeRobot dataset folder (see the module docstring)."""
    from mbi_cli.io.importers.common import RawDemo, finish, interp_state

    path = Path(path)
    if not path.is_dir():
        raise DataFormatError(f"{path}: a LeRobot dataset is a folder (meta/info.json, data/)")

    pq = _pyarrow()
    info = _info(path)
    cols = _state_columns(info, config, path / "meta" / "info.json", notes)
    fps = info.get("fps")
    if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
        raise DataFormatError(f"{path / 'meta' / 'info.json'}: fps: expected a rate > 0, {fps!r}")
    Ts, periodic = config.system.Ts, config.system.periodic_mask
    same_rate = abs(fps * Ts - 1.0) < 1e-6
    raws = []
    for e, frames in sorted(_frames(path, pq, cols).items()):
        frames.sort(key=lambda f: f[0])
        t = np.array([f[1] for f in frames])
        k = np.array([f[0] for f in frames], dtype=float)
        # LeRobot's timestamp is frame_index / fps, stored as float32: where it is that, the
        # exact value (float32 rounding would be interpolated into every resampled state)
        if np.all(np.abs(t - t[0] - (k - k[0]) / fps) <= 1e-4):
            t = (k - k[0]) / fps
        state = np.array([f[2] for f in frames], dtype=float)
        if len(frames) < 2:
            raise DataFormatError(f"{path}: episode {e}: {len(frames)} frame; expected 2 or more")
        t = t - t[0]
        if np.any(np.diff(t) <= 0):
            raise DataFormatError(f"{path}: episode {e}: timestamps do not increase by frame")
        if same_rate:
            t = Ts * np.arange(len(frames))  # the recorder's clock, not its rounding
        else:
            n = int(math.floor(t[-1] / Ts + 1e-9)) + 1
            grid = Ts * np.arange(n)
            cols = [interp_state(grid, t, state[:, j], periodic[j]) for j in range(len(periodic))]
            t, state = grid, np.column_stack(cols)
        raws.append(RawDemo(t=t, state=state, direction="", source=f"lerobot:{path.name}:{e}",
                         where=lambda i, e=e: f"episode {e}, frame {i}"))  # fmt: skip
    if not raws:
        raise DataFormatError(f"{path}: no episodes in its data files")
    if notes is not None:
        how = "at the config's rate" if same_rate else f"at {fps:g} fps, resampled to Ts = {Ts:g} s"
        notes.append(f"{path}: {len(raws)} episode(s) of {STATE_FEATURE}, {how}")
    return finish(raws, config, path, notes)


def export_lerobot(demo_set: DemoSet, folder: str | os.PathLike, *, overwrite: bool = True) -> Path:
    """Write ``demo_set`` as a LeRobot dataset folder (codebase version 2.1), atomically.

    ``meta/info.json`` (fps = 1 / Ts, features ``observation.state`` float64 named by the
    state names, ``timestamp`` float32, ``frame_index``, ``episode_index``, ``index``,
    ``task_index``), ``meta/episodes.jsonl``, ``meta/tasks.jsonl`` (one task, "mbi
    demonstration") and ``data/chunk-000/episode_NNNNNN.parquet``, one per demonstration. No
    ``action`` feature: demonstrations hold states only. :func:`read_lerobot` reads it back
    bit for bit. The folder is built beside ``folder`` and renamed into place.

    Raises
    ------
    OutputError
        ``folder`` exists and ``overwrite`` is False, or it exists and is not a LeRobot
        dataset (never replaced), or it cannot be written (nothing is changed).
    InputError
        An empty set, or pyarrow is missing.
    """
    from mbi_cli.storage.outputs import replace_folder

    pq = _pyarrow()
    import pyarrow as pa

    if not demo_set.demos:
        raise InputError(f"{folder}: expected a DemoSet with at least one demonstration")
    return replace_folder(
        folder,
        lambda tmp: _write_dataset(tmp, demo_set, pa, pq),
        "exported LeRobot dataset",
        overwrite=overwrite,
        replaceable=is_lerobot_dataset,
        kind="a LeRobot dataset folder (meta/info.json)",
    )


def _write_dataset(folder: Path, demo_set: DemoSet, pa: Any, pq: Any) -> None:
    Ts = float(demo_set.Ts)
    fps = 1.0 / Ts
    names = list(demo_set.state_names)
    lengths = [len(d.t) for d in demo_set.demos]
    task = "mbi demonstration"
    info = {
        "codebase_version": "v2.1",
        "robot_type": None,
        "fps": fps,
        "total_episodes": len(lengths),
        "total_frames": int(sum(lengths)),
        "total_tasks": 1,
        "total_videos": 0,
        "total_chunks": 1,
        "chunks_size": 1000,
        "splits": {"train": f"0:{len(lengths)}"},
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": None,
        "features": {
            STATE_FEATURE: {"dtype": "float64", "shape": [len(names)], "names": names},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            "frame_index": {"dtype": "int64", "shape": [1], "names": None},
            "episode_index": {"dtype": "int64", "shape": [1], "names": None},
            "index": {"dtype": "int64", "shape": [1], "names": None},
            "task_index": {"dtype": "int64", "shape": [1], "names": None},
        },
        "mbi": {"source": "mbi export", "Ts": Ts},
    }
    data = folder / "data" / "chunk-000"
    data.mkdir(parents=True)
    (folder / "meta").mkdir()
    (folder / "meta" / "info.json").write_text(json.dumps(info, indent=2) + "\n")
    episodes = [{"episode_index": i, "tasks": [str(task)], "length": n}
                for i, n in enumerate(lengths)]  # fmt: skip
    (folder / "meta" / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    (folder / "meta" / "tasks.jsonl").write_text(
        json.dumps({"task_index": 0, "task": str(task)}) + "\n"
    )
    start = 0
    for i, demo in enumerate(demo_set.demos):
        n = len(demo.t)
        frames = np.arange(n)
        table = pa.table({
            STATE_FEATURE: pa.array(list(np.asarray(demo.state, float)), pa.list_(pa.float64())),
            "timestamp": pa.array(frames / fps, pa.float32()),
            "frame_index": pa.array(frames, pa.int64()),
            "episode_index": pa.array(np.full(n, i), pa.int64()),
            "index": pa.array(start + frames, pa.int64()),
            "task_index": pa.array(np.zeros(n, np.int64), pa.int64()),
        })  # fmt: skip
        pq.write_table(table, data / f"episode_{i:06d}.parquet")
        start += n
