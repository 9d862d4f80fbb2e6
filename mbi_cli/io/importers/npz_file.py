"""NPZ files in (``numpy.savez``): see :mod:`mbi_cli.io.importers`, "NPZ"."""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.errors import DataFormatError
from mbi_cli.io.demos import TS_RTOL, DemoSet
from mbi_cli.io.importers import common
from mbi_cli.io.importers.common import (
    RawDemo,
    finish,
    fmt_bytes,
    open_input,
    short,
    ts_text,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config


#: Most arrays an NPZ file may hold.
MAX_NPZ_MEMBERS = 64
#: Formats by name; ``detect_format`` picks one from the suffix.


_NPZ_KNOWN = ("t", "state", "demo", "direction", "state_names")


def _npz_header(path: Path, zf: zipfile.ZipFile, key: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of array ``key`` from its .npy header (no data read)."""
    try:
        with zf.open(key + ".npy") as fp:
            version = np.lib.format.read_magic(fp)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
            else:
                raise DataFormatError(
                    f"{path}: array '{key}': .npy format version {version[0]}.{version[1]}, "
                    "expected 1.0 or 2.0"
                )
    except DataFormatError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataFormatError(f"{path}: array '{key}': not a readable .npy array ({exc})") from None
    return tuple(int(n) for n in shape), dtype


def _npz_array(path: Path, npz: Any, zf: zipfile.ZipFile, key: str, kinds: str, what: str):
    """Load array ``key`` after checking its header: type kinds, no objects, declared size."""
    shape, dtype = _npz_header(path, zf, key)
    if dtype.hasobject:
        raise DataFormatError(
            f"{path}: array '{key}' holds Python objects (pickled data); refused, expected {what}"
        )
    if dtype.kind not in kinds:
        raise DataFormatError(f"{path}: array '{key}' has dtype {dtype}, expected {what}")
    nbytes = math.prod(shape) * dtype.itemsize
    size = zf.getinfo(key + ".npy").file_size
    if nbytes > size or nbytes > common.MAX_IMPORT_BYTES:
        raise DataFormatError(
            f"{path}: array '{key}' declares shape {shape} ({fmt_bytes(nbytes)}), more than "
            "the file holds or mbi imports; refused"
        )
    try:
        return np.asarray(npz[key])
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataFormatError(f"{path}: array '{key}': cannot read it ({exc})") from None


def read_npz(path: str | os.PathLike, config: Config, notes: list[str] | None) -> DemoSet:
    """The demonstrations of an NPZ file (see :mod:`mbi_cli.io.importers`)."""
    path = Path(path)
    with open_input(path) as fh:
        if not zipfile.is_zipfile(fh):
            raise DataFormatError(
                f"{path}: not an NPZ file (a zip archive of .npy arrays, as numpy.savez writes)"
            )
        fh.seek(0)
        try:
            npz = np.load(fh, allow_pickle=False)
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise DataFormatError(f"{path}: not a readable NPZ file ({exc})") from None
        with npz:
            arrays = _npz_arrays(path, npz, notes)
    return _npz_demos(path, config, arrays, notes)


def _npz_arrays(path: Path, npz: Any, notes: list[str] | None) -> dict[str, np.ndarray]:
    zf = npz.zip
    infos = zf.infolist()
    if len(infos) > MAX_NPZ_MEMBERS:
        raise DataFormatError(
            f"{path}: holds {len(infos)} members, more than the {MAX_NPZ_MEMBERS} mbi reads"
        )
    total = sum(i.file_size for i in infos)
    if total > common.MAX_IMPORT_BYTES:
        raise DataFormatError(
            f"{path}: its arrays hold {fmt_bytes(total)} uncompressed, more than the "
            f"{fmt_bytes(common.MAX_IMPORT_BYTES)} mbi imports from one file; refused"
        )
    keys = {i.filename[:-4] for i in infos if i.filename.endswith(".npy")}
    for key in ("t", "state"):
        if key not in keys:
            raise DataFormatError(
                f"{path}: missing array '{key}'; expected arrays t (n,) and state (n, d), "
                "optionally demo, direction, state_names"
            )
    extra = sorted(k for k in keys if k not in _NPZ_KNOWN)
    extra += sorted(i.filename for i in infos if not i.filename.endswith(".npy"))
    if extra and notes is not None:
        notes.append(f"{path}: ignored {', '.join(map(short, extra))} (not an array mbi reads)")
    numbers, text = "fiu", "U"
    out = {
        "t": _npz_array(path, npz, zf, "t", numbers, "numbers"),
        "state": _npz_array(path, npz, zf, "state", numbers, "numbers"),
    }
    if "demo" in keys:
        out["demo"] = _npz_array(path, npz, zf, "demo", "iuU", "integers or text")
    if "direction" in keys:
        out["direction"] = _npz_array(path, npz, zf, "direction", text, "text")
    if "state_names" in keys:
        out["state_names"] = _npz_array(path, npz, zf, "state_names", text, "text")
    return out


def _npz_columns(path: Path, state: np.ndarray, arrays: dict, names: tuple[str, ...]):
    """The state columns in the config's order (by ``state_names`` when the file has it)."""
    d = len(names)
    if "state_names" not in arrays:
        if state.shape[1] != d:
            raise DataFormatError(
                f"{path}: array 'state' has {state.shape[1]} columns, expected {d} "
                f"({', '.join(names)}; or give the array 'state_names')"
            )
        return state
    file_names = arrays["state_names"]
    if file_names.shape != (state.shape[1],):
        raise DataFormatError(
            f"{path}: array 'state_names' has shape {file_names.shape}, expected "
            f"({state.shape[1]},), one name per column of 'state'"
        )
    file_names = [str(n) for n in file_names]
    missing = [n for n in names if n not in file_names]
    if missing:
        raise DataFormatError(
            f"{path}: array 'state_names' lacks {', '.join(map(short, missing))}; it has "
            f"{', '.join(map(short, file_names))}"
        )
    if len(set(file_names)) != len(file_names):
        raise DataFormatError(f"{path}: array 'state_names' names a column twice")
    return state[:, [file_names.index(n) for n in names]]


def _npz_demos(path: Path, config: Config, arrays: dict, notes: list[str] | None) -> DemoSet:
    s = config.system
    names, Ts = s.state_names, s.Ts
    t, state = arrays["t"], arrays["state"]
    if t.ndim != 1:
        raise DataFormatError(f"{path}: array 't' has shape {t.shape}, expected (n,)")
    n = t.shape[0]
    if state.ndim != 2 or state.shape[0] != n:
        raise DataFormatError(
            f"{path}: array 'state' has shape {state.shape}, expected ({n}, {len(names)}) to "
            "match 't'"
        )
    if n > common.MAX_IMPORT_ROWS:
        raise DataFormatError(
            f"{path}: {n:_} samples, more than the {common.MAX_IMPORT_ROWS:_} mbi imports from "
            "one file"
        )
    for key in ("demo", "direction"):
        if key in arrays and arrays[key].shape != (n,):
            raise DataFormatError(
                f"{path}: array '{key}' has shape {arrays[key].shape}, expected ({n},), one "
                "entry per sample"
            )
    state = _npz_columns(path, state, arrays, names)
    if not np.isfinite(t.astype(float)).all():
        i = int(np.argmin(np.isfinite(t)))
        raise DataFormatError(f"{path}: t[{i}] is {t[i]}; expected finite numbers")
    bad = ~np.isfinite(state.astype(float))
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise DataFormatError(
            f"{path}: state[{i}, {j}] (state '{names[j]}') is {state[i, j]}; expected finite "
            "numbers"
        )
    # runs of equal demo labels, in file order; a label that comes back is a mistake
    if "demo" in arrays:
        labels = arrays["demo"]
        cuts = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    else:
        labels, cuts = None, np.array([], dtype=int)
    starts = np.concatenate([[0], cuts]).astype(int)
    ends = np.concatenate([cuts, [n]]).astype(int)
    raws: list[RawDemo] = []
    seen: dict[str, int] = {}
    for a, b in zip(starts, ends, strict=True):
        name = "" if labels is None else str(labels[a])
        if labels is not None and name in seen:
            raise DataFormatError(
                f"{path}: demo[{a}]: demonstration {short(name)} appears again after other "
                f"samples (it started at index {seen[name]}); expected each demonstration's "
                "samples together"
            )
        seen[name] = a
        of = f" (demonstration {short(name)})" if labels is not None else ""
        if b - a < 2:
            raise DataFormatError(f"{path}: t[{a}]{of}: 1 sample; expected at least 2")
        seg = t[a:b]
        # integer clocks subtract exactly; floats are already what the file holds
        rel = (seg - seg[0]).astype(float)
        step = np.diff(rel)
        nonpos = step <= 0
        if nonpos.any():
            i = a + int(np.argmax(nonpos)) + 1
            raise DataFormatError(
                f"{path}: t[{i}] = {t[i].item()!r} is not greater than t[{i - 1}] = "
                f"{t[i - 1].item()!r}{of}; expected t strictly increasing within a demonstration"
            )
        off = np.abs(step - Ts) > TS_RTOL * Ts
        if off.any():
            i = a + int(np.argmax(off)) + 1
            raise DataFormatError(
                f"{path}: t[{i}]{of}: time step {step[i - a - 1]:.9g} s differs from "
                f"{ts_text(config)}; every demonstration must be sampled at Ts"
            )
        direction = ""
        if "direction" in arrays:
            dirs = arrays["direction"][a:b]
            if (dirs != dirs[0]).any():
                i = a + int(np.argmax(dirs != dirs[0]))
                raise DataFormatError(
                    f"{path}: direction[{i}] = {short(str(dirs[i - a]))} differs from "
                    f"direction[{a}] = {short(str(dirs[0]))}{of}; expected one per demonstration"
                )
            direction = str(dirs[0])
        raws.append(
            RawDemo(
                t=rel,
                state=np.array(state[a:b], dtype=float),
                direction=direction,
                source=f"import:{path.name}" + (f":{name}" if labels is not None else ""),
                where=lambda i, a=a: f"sample {a + i}",
            )
        )
    return finish(raws, config, path, notes)


# -- ROS mapping (the config's importer.ros) -------------------------------------------------
