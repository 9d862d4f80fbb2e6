"""The LLR estimator: Algorithm 1 (prediction) and Algorithm 2 (online learning)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

import h5py
import numpy as np

from mbi_cli.errors import DataFormatError, InputError, NotFittedError
from mbi_cli.llr import index as kdindex
from mbi_cli.llr import kernels
from mbi_cli.llr.change import ChangeWatch
from mbi_cli.llr.metric import TWO_PI, wrap_inputs
from mbi_cli.storage.hdf5 import (
    annotate,
    atomic_h5,
    dataset_options,
    open_mbi,
    read_dataset,
    read_str_list,
    str_list,
)
from mbi_cli.storage.untrusted import (
    attr_bool,
    attr_bool_list,
    attr_float,
    attr_float_list,
    attr_int,
    attr_str,
    dataset_shape,
)

#: File kinds that hold an LLR memory.
MEMORY_KINDS = ("llr", "reference", "inverse")
#: The eviction rules of a bounded memory (``LLR(replace=...)``).
REPLACE = ("relevance", "oldest", "adaptive")
#: Most samples a memory file may hold (and largest n_max it may declare).
MAX_FILE_SAMPLES = 10_000_000
#: Largest k a memory file may declare.
MAX_FILE_K = 100_000
#: Most input or output dimensions a memory file may declare.
MAX_FILE_DIM = 256
#: Largest ``next_id`` a memory file may declare: sample numbers are int64, and a memory must
#: be able to go on learning (2**62 leaves 4.6e18 more samples; 2**63 - 1 overflowed).
MAX_FILE_NEXT_ID = 2**62
#: How far a stored periodic input may lie beyond [-pi, pi] (rounding at the wrap point).
_PERIODIC_TOL = 1e-9


def _as_bool_vector(value, n: int, name: str) -> np.ndarray:
    if value is None:
        return np.zeros(n, dtype=bool)
    arr = np.asarray(value)
    if arr.shape != (n,):
        raise InputError(f"{name}: expected {n} values (one per input), got shape {arr.shape}")
    return arr.astype(bool)


class LLR:
    """Local linear regression over a bounded sample memory (Sections II-III of the paper).

    Parameters
    ----------
    n_inputs, n_outputs : int
        Dimensions ``d_in`` of x and ``d_out`` of y.
    k : int
        Number of nearest neighbours of each local fit (>= 1).
    weights : sequence of float, shape (d_in,), optional
        Weights ``w_d > 0`` of the weighted L1 metric ``sum_d w_d |x_d - q_d|`` (default 1).
    periodic : sequence of bool, shape (d_in,), optional
        Input dimensions that are angles with period 2*pi.
    n_max : int or None
        Memory capacity for :meth:`learn` (memory management removes the least relevant
        sample beyond it). None: unbounded (a static memory filled with :meth:`add`).
    gamma : float in (0, 1]
        Relevance forgetting factor of the running average.
    adjust : bool
        Sample adjustment (Section III-B): neighbours' outputs are set to the local fit.
    guard : bool
        Extrapolation guard for :meth:`predict` (see below).
    ridge : float
        Relative ridge on the local slopes (see below).
    rcond : float in [0, 1)
        Dependence tolerance of the local fit (see below).
    replace : {"relevance", "oldest", "adaptive"}
        Which sample :meth:`learn` removes beyond ``n_max``: the least relevant (the paper's
        memory management), the oldest (first-in-first-out, a baseline for comparison), or
        ``adaptive``: the paper's, switching to the oldest for ``n_max`` evictions when the
        new samples' a-priori error says the function has changed
        (:mod:`mbi_cli.llr.change`; its state travels in :attr:`meta`).
    input_names, output_names : sequence of str, optional
        Names stored with the memory (for files and plots).
    index : {"auto", "scan", "kdtree"}
        How neighbours are found: ``"scan"`` reads every sample (fastest for small
        memories), ``"kdtree"`` uses the exact index of :mod:`mbi_cli.llr.index` (a k-d tree,
        a buffer of recent samples, and a heap for eviction), ``"auto"`` scans until the
        memory holds :func:`mbi_cli.llr.index.auto_threshold` samples and then switches to the
        index. Results are identical either way (same neighbours, ties, predictions and
        evictions); only the time differs. The index is derived state: never stored in files,
        rebuilt when needed (after loading or adopting a memory, on its first use).

    Notes
    -----
    Decisions the paper leaves open:

    * **Periodic inputs.** Distances use wrapped differences, and the local fit is made in
      coordinates centred on the query, ``z_i = w * wrap(x_i - q)``, so the prediction is the
      fit's value at ``z = 0``. A function sampled across +/-pi is therefore predicted
      continuously there, and the result does not change if the whole data set is rotated.
      Outputs are never wrapped: model state *changes* rather than angles.
    * **Small memories.** With fewer than k samples, the fit uses all there are; with one
      sample the prediction is its output. An empty memory raises NotFittedError.
    * **Singular local systems.** The slopes solve the centred normal equations with a ridge
      ``ridge * trace(Zc^T Zc) / d_in`` (Cholesky). An input direction whose Cholesky pivot
      falls below ``rcond`` times its diagonal -- within that tolerance a linear combination of
      the earlier inputs among the neighbours (near-duplicates, collinear inputs) -- is dropped
      from the fit (slope 0) rather than given a huge slope fitted to rounding noise. If the
      neighbours do not spread at all the slopes are zero and the prediction is the
      neighbours' mean. Never NaN. Well-spread neighbours are fitted exactly.
    * **Extrapolation guard.** When on, the local model is evaluated at the query clamped,
      dimension by dimension, to the bounding box of its k neighbours (in query-centred,
      wrapped coordinates), so a prediction never extends the local plane beyond the inputs
      that support it. :meth:`predict_with_info` tells when the clamp was active.
    * **Learning** uses the plain local fit at the new sample (the guard is not applied), and
      the first sample into an empty memory gets relevance 0 (there is no model to compare).
    * **Ties.** Equal distances, and equal relevances at eviction, resolve to the older
      sample, so results do not depend on where samples sit in memory.
    * **Bad input.** NaN/inf or a wrong shape raises InputError naming the argument.
    """

    def __init__(
        self,
        n_inputs: int,
        n_outputs: int,
        k: int,
        weights: Sequence[float] | np.ndarray | None = None,
        periodic: Sequence[bool] | np.ndarray | None = None,
        n_max: int | None = None,
        gamma: float = 0.9,
        adjust: bool = True,
        guard: bool = False,
        ridge: float = 1e-12,
        rcond: float = 1e-6,
        replace: str = "relevance",
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        index: str = "auto",
    ) -> None:
        for name, v in (("n_inputs", n_inputs), ("n_outputs", n_outputs), ("k", k)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise InputError(f"{name}: expected an integer >= 1, got {v!r}")
        if n_max is not None and (
            isinstance(n_max, bool) or not isinstance(n_max, int | np.integer) or n_max < 1
        ):
            raise InputError(f"n_max: expected an integer >= 1 or None, got {n_max!r}")
        if not isinstance(gamma, int | float) or not (0.0 < float(gamma) <= 1.0):
            raise InputError(f"gamma: expected a number in (0, 1], got {gamma!r}")
        if not isinstance(ridge, int | float) or not (0.0 <= float(ridge) < 1.0):
            raise InputError(f"ridge: expected a number in [0, 1), got {ridge!r}")
        if not isinstance(rcond, int | float) or not (0.0 <= float(rcond) < 1.0):
            raise InputError(f"rcond: expected a number in [0, 1), got {rcond!r}")
        self.rcond = float(rcond)
        if replace not in REPLACE:
            raise InputError(
                f"replace: expected 'relevance', 'oldest' or 'adaptive', got {replace!r}"
            )
        self.replace = replace
        #: the change watch of ``replace="adaptive"`` (None otherwise)
        self.watch: ChangeWatch | None = ChangeWatch() if replace == "adaptive" else None
        if index not in ("auto", "scan", "kdtree"):
            raise InputError(f"index: expected 'auto', 'scan' or 'kdtree', got {index!r}")
        self.index = index
        self.n_inputs = int(n_inputs)
        self.n_outputs = int(n_outputs)
        self.k = int(k)
        w = np.ones(self.n_inputs) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (self.n_inputs,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError(
                f"weights: expected {self.n_inputs} finite positive numbers, got {weights!r}"
            )
        self.weights = w
        self.periodic = _as_bool_vector(periodic, self.n_inputs, "periodic")
        self.n_max = None if n_max is None else int(n_max)
        self.gamma = float(gamma)
        self.adjust = bool(adjust)
        self.guard = bool(guard)
        self.ridge = float(ridge)
        self.input_names = self._names(input_names, self.n_inputs, "input_names", "x")
        self.output_names = self._names(output_names, self.n_outputs, "output_names", "y")
        self._period = np.where(self.periodic, TWO_PI, 0.0)
        self._wp = np.stack([self.weights, self._period])
        self._hp = kernels.pack_hyperparameters(
            self.k, self.gamma, self.adjust, self.ridge, self.guard, replace == "oldest",
            0 if self.n_max is None else self.n_max, self.rcond,
        )  # fmt: skip
        # memory size from which the index is used (never: beyond any size this model reaches)
        never = MAX_FILE_SAMPLES + 2
        if index == "kdtree":
            self._index_at = 0
        elif index == "scan":
            self._index_at = never
        else:
            at = kdindex.auto_threshold(self.n_inputs)
            self._index_at = never if self.n_max is not None and self.n_max < at else at
        self._index_params = kdindex.IndexParams()
        self._index: tuple | None = None
        self._index_store: tuple | None = None  # (params, capacity, arrays) for reuse
        cap = (self.n_max + 1) if self.n_max is not None else 64
        self._alloc(cap)
        if self.n_max is not None and self.n_max >= self._index_at:
            # compiled, allocated (and its pages touched) now: the control step in which the
            # memory reaches its switch size then only builds the index
            _warm_index()
            self._index_arrays()
        self._n = 0
        self._next_id = 0
        #: what a user of the model records about how it was learned (e.g. the imitation
        #: loop's ``delay_samples``): names -> numbers, strings or booleans, kept in its file
        self.meta: dict[str, int | float | str | bool] = {}
        #: settings chosen from the data (``auto``) and the evidence, e.g. ``{"ridge":
        #: {"value": 0.01, "candidates": [...], "score": [...], ...}}``; kept in its file
        self.chosen: dict[str, dict] = {}
        self._info = np.zeros(6)
        self._nb_idx = np.empty(self.k, dtype=np.int64)

    # ------------------------------------------------------------------ memory
    @staticmethod
    def _names(names, n: int, arg: str, prefix: str) -> tuple[str, ...]:
        if names is None:
            return tuple(f"{prefix}{i}" for i in range(n))
        names = tuple(str(s) for s in names)
        if len(names) != n:
            raise InputError(f"{arg}: expected {n} names, got {len(names)}")
        return names

    def _alloc(self, cap: int) -> None:
        self._X = np.zeros((self.n_inputs, cap))
        self._Y = np.zeros((cap, self.n_outputs))
        self._eps = np.zeros(cap)
        self._ids = np.zeros(cap, dtype=np.int64)
        self._buf2 = np.empty((2, cap))  # the scan's search state: its distance scratch
        self._index = None  # sized for the old arrays: rebuilt on its next use
        self._index_store = None

    def _search(self):
        """The search state the kernels take (:mod:`mbi_cli.llr.search`): the index once the
        memory has reached its size (built now if due), else the scan's scratch."""
        ix = self._index
        if ix is not None:
            return ix
        if self._n >= self._index_at:
            return self._ix()
        return self._buf2

    def _ix(self) -> tuple | None:
        """The index to search (built now if the memory has reached its size), or None."""
        ix = self._index
        if ix is None and self._n >= self._index_at:
            _warm_index()
            ix = self._index_arrays()
            kdindex.build(
                self._X, self._eps, self._ids, self._n, self._next_id, self._wp,
                self._oldest_first(), ix,
            )  # fmt: skip
            self._index = ix
        return ix

    def _index_arrays(self) -> tuple:
        """Index arrays for this capacity and tuning (kept for rebuilds after load/adopt)."""
        cap = self._eps.shape[0]
        store = self._index_store
        if store is None or store[0] is not self._index_params or store[1] != cap:
            store = (self._index_params, cap, kdindex.allocate(self.n_inputs, cap,
                                                               self._index_params))  # fmt: skip
            self._index_store = store
        return store[2]

    def _grow(self, need: int) -> None:
        cap = self._eps.shape[0]
        if need <= cap:
            return
        new_cap = max(need, 2 * cap)
        X, Y, eps, ids, n = self._X, self._Y, self._eps, self._ids, self._n
        self._alloc(new_cap)
        self._X[:, :n] = X[:, :n]
        self._Y[:n] = Y[:n]
        self._eps[:n] = eps[:n]
        self._ids[:n] = ids[:n]

    def __len__(self) -> int:
        return self._n

    @property
    def inputs(self) -> np.ndarray:
        """Stored inputs, shape (n, d_in) (a copy; periodic entries wrapped to [-pi, pi))."""
        return self._X[:, : self._n].T.copy()

    @property
    def outputs(self) -> np.ndarray:
        """Stored outputs, shape (n, d_out) (a copy)."""
        return self._Y[: self._n].copy()

    @property
    def relevance(self) -> np.ndarray:
        """Relevance eps_i of each stored sample, shape (n,) (a copy)."""
        return self._eps[: self._n].copy()

    @property
    def ids(self) -> np.ndarray:
        """Insertion number of each stored sample, shape (n,) (a copy)."""
        return self._ids[: self._n].copy()

    @property
    def n_inserted(self) -> int:
        """Samples inserted since the memory was created (including evicted ones)."""
        return self._next_id

    # ------------------------------------------------------------------ checks
    def _check_rows(self, a, name: str, width: int) -> np.ndarray:
        arr = np.asarray(a, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != width:
            raise InputError(
                f"{name}: expected shape ({width},) or (m, {width}), got {np.shape(a)}"
            )
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{name}: contains NaN or inf")
        return arr

    # ------------------------------------------------------------------ API
    def add(self, X, Y) -> LLR:
        """Insert samples as they are (no learning step), e.g. from demonstrations.

        Parameters
        ----------
        X : (m, d_in) or (d_in,)
        Y : (m, d_out) or (d_out,)

        Their relevance is 0. With a bounded memory (``n_max``) adding beyond capacity is an
        error: use :meth:`learn` for memory management.
        """
        X = self._check_rows(X, "X", self.n_inputs)
        Y = self._check_rows(Y, "Y", self.n_outputs)
        if X.shape[0] != Y.shape[0]:
            raise InputError(f"X and Y: {X.shape[0]} inputs but {Y.shape[0]} outputs")
        m = X.shape[0]
        if self.n_max is not None and self._n + m > self.n_max:
            raise InputError(f"X: adding {m} samples to {self._n} exceeds n_max={self.n_max}")
        self._grow(self._n + m + 1)
        Xw = X.copy()
        for row in Xw:
            wrap_inputs(row, self._period)
        sl = slice(self._n, self._n + m)
        self._X[:, sl] = Xw.T
        self._Y[sl] = Y
        self._eps[sl] = 0.0
        self._ids[sl] = np.arange(self._next_id, self._next_id + m)
        ix = self._index
        if ix is not None:
            st = ix[0]
            if st[kdindex.ST_NB] + m <= st[kdindex.ST_BCAP] // 2:
                kdindex.add_samples(
                    self._X, self._eps, self._ids, self._n, self._n + m, self._wp,
                    self._oldest_first(), ix,
                )  # fmt: skip
            else:  # many at once: one build on the next use is cheaper
                self._index = None
        self._n += m
        self._next_id += m
        return self

    def predict_with_info(self, x) -> tuple[np.ndarray, np.ndarray | bool]:
        """Algorithm 1, also telling where the extrapolation guard clamped the query.

        Parameters
        ----------
        x : (d_in,) or (m, d_in)

        Returns
        -------
        y : (d_out,) or (m, d_out)
        guarded : bool or (m,) bool
        """
        if self._n == 0:
            raise NotFittedError("LLR.predict: the memory is empty (add or learn samples first)")
        arr = np.asarray(x, dtype=float)
        S = self._search()
        if arr.ndim == 1 and arr.shape[0] == self.n_inputs:
            out = np.empty(self.n_outputs)
            status = kernels.predict_one(
                self._X, self._Y, self._ids, self._n, self._wp, self._hp, arr, out, S
            )
            if status < 0:
                raise InputError("x: contains NaN or inf")
            return out, status == 1
        if arr.ndim != 2 or arr.shape[1] != self.n_inputs:
            raise InputError(
                f"x: expected shape ({self.n_inputs},) or (m, {self.n_inputs}), got {arr.shape}"
            )
        Q = np.ascontiguousarray(arr)
        out = np.empty((Q.shape[0], self.n_outputs))
        guarded = np.empty(Q.shape[0], dtype=np.bool_)
        status = kernels.predict_batch(
            self._X, self._Y, self._ids, self._n, self._wp, self._hp, Q, out, guarded, S
        )
        if status != kernels.OK:
            raise InputError("x: contains NaN or inf")
        return out, guarded

    def predict(self, x) -> np.ndarray:
        """Algorithm 1: the local affine fit of the k nearest samples, evaluated at ``x``.

        Parameters
        ----------
        x : (d_in,) or (m, d_in)

        Returns
        -------
        (d_out,) or (m, d_out)
        """
        return self.predict_with_info(x)[0]

    def learn(self, x, y) -> dict:
        """Algorithm 2 (LLR_Learn) for one sample: relevance, adjustment, insertion, eviction.

        Parameters
        ----------
        x : (d_in,)
        y : (d_out,)

        Returns
        -------
        dict
            ``relevance`` of the new sample, ``evicted_id`` (None if nothing was removed) and
            ``n_neighbours`` used by the local fit.
        """
        xa, ya = self._check_sample(x, y)
        n = kernels.learn_one(
            self._X, self._Y, self._eps, self._ids, self._n, self._wp, self._hp, xa, ya,
            self._next_id, self._info, self._search(),
        )  # fmt: skip
        if n < 0:
            self._raise_non_finite(x=xa, y=ya)
        return self._after_learn(n)

    def query_and_learn(self, q, x, y) -> tuple[np.ndarray, bool, dict]:
        """Predict at ``q``, then learn ``(x, y)``: one control step's work on this memory.

        The same as :meth:`predict_with_info` followed by :meth:`learn` (the prediction sees
        the memory before the learning step), with one pass over memory for both neighbour
        searches. Algorithm 3 queries the inverse model at ``[s_t, s_hat_{t+1}]`` and learns
        the previous transition ``[s_{t-1}, s_t] -> u_{t-1}`` in every step.

        Parameters
        ----------
        q : (d_in,); x : (d_in,); y : (d_out,)

        Returns
        -------
        prediction : (d_out,)
        guarded : bool
        info : dict, as returned by :meth:`learn`
        """
        if self._n == 0:
            raise NotFittedError("LLR.query_and_learn: the memory is empty")
        qa = np.asarray(q, dtype=float)
        if qa.shape != (self.n_inputs,):
            raise InputError(f"q: expected shape ({self.n_inputs},), got {np.shape(q)}")
        xa, ya = self._check_sample(x, y)
        out = np.empty(self.n_outputs)
        n = kernels.query_and_learn(
            self._X, self._Y, self._eps, self._ids, self._n, self._wp, self._hp, qa, xa, ya,
            self._next_id, self._info, out, self._search(),
        )  # fmt: skip
        if n < 0:
            self._raise_non_finite(q=qa, x=xa, y=ya)
        vals = self._info.tolist()
        return out, vals[4] == 1.0, self._after_learn(n, vals)

    def _check_sample(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        xa = np.asarray(x, dtype=float)
        ya = np.asarray(y, dtype=float)
        if xa.shape != (self.n_inputs,):
            raise InputError(f"x: expected shape ({self.n_inputs},), got {np.shape(x)}")
        if ya.shape != (self.n_outputs,):
            raise InputError(f"y: expected shape ({self.n_outputs},), got {np.shape(y)}")
        if self.n_max is None:
            self._grow(self._n + 1)
        return xa, ya

    @staticmethod
    def _raise_non_finite(**arrays: np.ndarray) -> None:
        for name, a in arrays.items():
            if not np.all(np.isfinite(a)):
                raise InputError(f"{name}: contains NaN or inf")
        raise InputError("input contains NaN or inf")  # pragma: no cover - kernel agrees

    def _oldest_first(self) -> bool:
        """Whether evictions take the oldest sample now (``oldest``, or ``adaptive`` after a
        change)."""
        return self.replace == "oldest" or (self.watch is not None and self.watch.oldest_first)

    def _watched(self, err: float) -> None:
        """``adaptive``: one new sample's a-priori error into the watch; the eviction order
        follows it (the index's order too: rebuilt on its next use)."""
        watch = self.watch
        if watch is None or self.n_max is None:
            return
        before = watch.oldest_first
        watch.update(err, self.n_max)
        if watch.oldest_first != before:
            self._follow_watch()
            self._index = None

    def _follow_watch(self) -> None:
        """The kernels' eviction flag as the change watch says (``adaptive`` only)."""
        self._hp[kernels.HP_EVICT_OLDEST] = 1.0 if self._oldest_first() else 0.0

    def _after_learn(self, n: int, info: list[float] | None = None) -> dict:
        self._n = n
        self._next_id += 1
        info = self._info.tolist() if info is None else info  # one conversion, not four
        self._watched(info[0])
        ev = int(info[1])
        return {
            "relevance": info[0],
            "evicted_id": None if ev < 0 else ev,
            "n_neighbours": int(info[3]),
        }

    def adopt_memory(self, other: LLR) -> LLR:
        """Take over the samples of ``other`` (inputs, outputs, relevances, ids) exactly, keeping
        this model's hyperparameters: a saved memory run with new settings (k, gamma, guard...).

        Raises InputError when the dimensions differ or the memory exceeds this ``n_max``.
        """
        if (other.n_inputs, other.n_outputs) != (self.n_inputs, self.n_outputs):
            raise InputError(
                f"adopt_memory: the memory maps {other.n_inputs} -> {other.n_outputs}, this "
                f"model {self.n_inputs} -> {self.n_outputs}"
            )
        n = len(other)
        if self.n_max is not None and n > self.n_max:
            raise InputError(f"adopt_memory: {n} samples exceed n_max = {self.n_max}")
        self._grow(n + 1)
        self._X[:, :n] = other._X[:, :n]
        self._Y[:n] = other._Y[:n]
        self._eps[:n] = other._eps[:n]
        self._ids[:n] = other._ids[:n]
        self._n, self._next_id = n, other._next_id
        self.meta = dict(other.meta)
        self.chosen = json.loads(json.dumps(other.chosen))  # a deep copy
        self._index = None  # derived from the samples: rebuilt on its next use
        if self.watch is not None:  # the other's watch goes on (a saved one from its meta)
            src = other.watch
            self.watch = ChangeWatch.from_meta(other.meta if src is None else src.as_meta())
            self._follow_watch()
        return self

    def neighbours(self, x) -> np.ndarray:
        """Insertion ids of the k nearest samples to ``x`` ``(d_in,)``, nearest first."""
        xa = self._check_rows(x, "x", self.n_inputs)[0].copy()
        if self._n == 0:
            raise NotFittedError("LLR.neighbours: the memory is empty")
        kk = kernels.neighbours(
            self._X, self._ids, self._n, self._wp, self.k, xa, self._nb_idx, self._search()
        )
        return self._ids[self._nb_idx[:kk]].copy()

    # ------------------------------------------------------------------ files
    def hyperparameters(self) -> dict:
        """The constructor arguments, enough to rebuild an empty model of the same kind."""
        return {
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "k": self.k,
            "weights": self.weights.tolist(),
            "periodic": self.periodic.tolist(),
            "n_max": self.n_max,
            "gamma": self.gamma,
            "adjust": self.adjust,
            "guard": self.guard,
            "ridge": self.ridge,
            "rcond": self.rcond,
            "replace": self.replace,
            "input_names": list(self.input_names),
            "output_names": list(self.output_names),
            "index": self.index,
        }

    def write_group(self, g) -> None:
        """Write the memory into the HDF5 group ``g`` (layout in ``docs/formats.md``)."""
        n = self._n
        comp = dataset_options(compress=n >= 1024)
        what = {
            "inputs": "sample inputs x_i, one column per input_names",
            "outputs": "sample outputs y_i (adjusted by learning), one column per output_names",
            "relevance": "running average of each sample's squared fit error (memory management)",
            "ids": "insertion number of each sample (older = smaller)",
        }
        for name, data in (("inputs", self._X[:, :n].T), ("outputs", self._Y[:n]),
                           ("relevance", self._eps[:n]), ("ids", self._ids[:n])):  # fmt: skip
            annotate(g.create_dataset(name, data=data, **comp), what[name])
        g.attrs["n_max_meaning"] = "memory size bound; -1 = unbounded"
        g.attrs["k"] = self.k
        g.attrs["weights"] = self.weights
        g.attrs["periodic"] = self.periodic
        g.attrs["n_max"] = -1 if self.n_max is None else self.n_max
        g.attrs["gamma"] = self.gamma
        g.attrs["adjust"] = self.adjust
        g.attrs["guard"] = self.guard
        g.attrs["ridge"] = self.ridge
        g.attrs["rcond"] = self.rcond
        g.attrs["replace"] = self.replace
        g.attrs["next_id"] = self._next_id
        g.attrs["input_names"] = str_list(self.input_names)
        g.attrs["output_names"] = str_list(self.output_names)
        meta = dict(self.meta)
        if self.watch is not None:
            meta.update(self.watch.as_meta())
        if meta:
            g.attrs["meta"] = json.dumps(meta, sort_keys=True)
        if self.chosen:
            g.attrs["chosen"] = json.dumps(self.chosen, sort_keys=True)

    @classmethod
    def read_group(cls, g, path: str | os.PathLike) -> LLR:
        """Rebuild a model from a group written by :meth:`write_group`.

        Every attribute is type- and range-checked and every dataset's shape checked from
        metadata before any sample is read, so a damaged or hostile file cannot make this
        allocate more than its declared (bounded) memory. The samples must then be finite,
        with non-negative relevances, unique ids below ``next_id`` and periodic inputs
        within [-pi, pi].

        Raises
        ------
        DataFormatError
            Naming the file and the attribute or dataset, and what was expected.
        """
        where = str(path)
        k = attr_int(g, "k", path, 1, MAX_FILE_K)
        n_max = attr_int(g, "n_max", path, -1, MAX_FILE_SAMPLES)
        if n_max == 0:
            raise DataFormatError(
                f"{path}: attribute 'n_max' of '{g.name}' is 0, expected -1 (unbounded) or >= 1"
            )
        in_shape = dataset_shape(g, "inputs", where)
        out_shape = dataset_shape(g, "outputs", where)
        if len(in_shape) != 2 or not 1 <= in_shape[1] <= MAX_FILE_DIM:
            raise DataFormatError(
                f"{path}: dataset 'inputs' has shape {in_shape}, expected (n, d) with "
                f"1 <= d <= {MAX_FILE_DIM}"
            )
        n, d = in_shape
        if len(out_shape) != 2 or out_shape[0] != n or not 1 <= out_shape[1] <= MAX_FILE_DIM:
            raise DataFormatError(
                f"{path}: dataset 'outputs' has shape {out_shape}, expected ({n}, m) with "
                f"1 <= m <= {MAX_FILE_DIM}"
            )
        m = out_shape[1]
        limit = MAX_FILE_SAMPLES if n_max < 0 else n_max
        if n > limit:
            raise DataFormatError(
                f"{path}: memory holds {n} samples, more than "
                + (f"n_max = {n_max}" if n_max > 0 else f"the {MAX_FILE_SAMPLES} mbi reads")
            )
        next_id = attr_int(g, "next_id", path, n, MAX_FILE_NEXT_ID)
        try:
            model = cls(
                n_inputs=d,
                n_outputs=m,
                k=k,
                weights=attr_float_list(g, "weights", path, d),
                periodic=attr_bool_list(g, "periodic", path, d),
                n_max=None if n_max < 0 else n_max,
                gamma=attr_float(g, "gamma", path, 0.0, 1.0, lo_open=True),
                adjust=attr_bool(g, "adjust", path),
                guard=attr_bool(g, "guard", path),
                ridge=attr_float(g, "ridge", path, 0.0, 1.0),
                rcond=attr_float(g, "rcond", path, 0.0, 1.0),
                replace=attr_str(g, "replace", path),
                input_names=read_str_list(g, "input_names", path, d),
                output_names=read_str_list(g, "output_names", path, m),
            )
        except InputError as exc:
            raise DataFormatError(f"{path}: invalid LLR memory: {exc}") from None
        X = read_dataset(g, "inputs", path, (n, d))
        Y = read_dataset(g, "outputs", path, (n, m))
        eps = read_dataset(g, "relevance", path, (n,))
        ids = read_dataset(g, "ids", path, (n,), np.int64, integral=True)
        for name, arr in (("inputs", X), ("outputs", Y), ("relevance", eps)):
            if not np.all(np.isfinite(arr)):
                raise DataFormatError(f"{path}: dataset '{name}' contains NaN or inf")
        if (eps < 0).any():
            raise DataFormatError(f"{path}: dataset 'relevance' holds negative values")
        if n and (ids.min() < 0 or ids.max() >= next_id or np.unique(ids).size != n):
            raise DataFormatError(
                f"{path}: dataset 'ids' must hold {n} distinct sample numbers in "
                f"[0, next_id = {next_id})"
            )
        if model.periodic.any() and n:
            angles = X[:, model.periodic]
            if (np.abs(angles) > np.pi + _PERIODIC_TOL).any():
                raise DataFormatError(
                    f"{path}: dataset 'inputs' holds periodic values outside [-pi, pi]"
                )
        model._grow(n + 1)
        model._X[:, :n] = X.T
        model._Y[:n] = Y
        model._eps[:n] = eps
        model._ids[:n] = ids
        model._n = n
        model._next_id = next_id
        model.meta = _read_meta(g, path)
        model.chosen = _read_chosen(g, path)
        model._index = None  # derived state, built on first use
        if model.watch is not None:
            model.watch = ChangeWatch.from_meta(model.meta)
            model._follow_watch()
        return model

    def save(self, path: str | os.PathLike, kind: str = "llr", config_yaml: str = "") -> None:
        """Write the memory to an HDF5 file atomically (an exact round trip).

        Parameters
        ----------
        path : target file; replaced only once the new file is complete
        kind : file kind, one of ``"llr"``, ``"reference"``, ``"inverse"``
        config_yaml : YAML of the config that produced the model, stored as root attribute
        """
        if kind not in MEMORY_KINDS:
            raise InputError(f"kind: expected one of {MEMORY_KINDS}, got {kind!r}")
        with atomic_h5(path, kind, config_yaml) as f:
            self.write_group(f.create_group("memory"))

    @classmethod
    def load(cls, path: str | os.PathLike, kinds: Sequence[str] = MEMORY_KINDS) -> LLR:
        """Read a memory written by :meth:`save`.

        Raises DataFormatError when the file is missing, truncated, not an LLR memory, or
        inconsistent; the message names the file and what was wrong.
        """
        with open_mbi(path, kinds) as f:
            if "memory" not in f or not isinstance(f["memory"], h5py.Group):
                raise DataFormatError(f"{path}: missing group '/memory'")
            return cls.read_group(f["memory"], path)

    def __repr__(self) -> str:
        return (
            f"LLR(n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, k={self.k}, "
            f"n={self._n}, n_max={self.n_max}, gamma={self.gamma}, adjust={self.adjust}, "
            f"guard={self.guard})"
        )


#: The most characters of a memory's ``meta`` attribute that a reader accepts.
MAX_META_CHARS = 4096


def _read_meta(g, path) -> dict:
    """The optional ``meta`` attribute: a JSON object of names -> scalars (checked)."""
    return _json_object(g, path, "meta", MAX_META_CHARS, (int, float, str, bool),
                        "names -> scalars")  # fmt: skip


#: The most characters of a memory's ``chosen`` attribute that a reader accepts.
MAX_CHOSEN_CHARS = 16384


def _read_chosen(g, path) -> dict:
    """The optional ``chosen`` attribute: a JSON object of setting names -> objects."""
    return _json_object(g, path, "chosen", MAX_CHOSEN_CHARS, (dict,), "setting names -> objects")


def _json_object(g, path, name: str, most: int, kinds: tuple, what: str) -> dict:
    """An optional JSON-object attribute of ``g`` whose values are of ``kinds``: {} when
    absent; DataFormatError naming the file and attribute when it is not one."""
    if name not in g.attrs:
        return {}
    raw = g.attrs[name]
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    where = f"{path}: attribute '{name}' of '{g.name}'"
    if not isinstance(raw, str) or len(raw) > most:
        raise DataFormatError(f"{where}: expected a JSON object of at most {most} chars")
    try:
        value = json.loads(raw)
    except ValueError:
        raise DataFormatError(f"{where}: not valid JSON") from None
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, kinds) for k, v in value.items()
    ):
        raise DataFormatError(f"{where}: expected a JSON object of {what}")
    return value


def reference_step(reference: LLR, s) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(ds, desired, guarded)`` of a reference model (state -> wrapped state change) at
    the state ``s`` ``(d,)``, exactly as :class:`ControlStepper` computes them.

    With the reference's guard on, the query is clamped to the neighbours' box (as in
    :meth:`LLR.predict`) and, in addition, the desired next state ``s + ds`` is kept inside
    the bounding box of the neighbours' demonstrated next states ``x_i + y_i``: the motion
    stays within the domain of the demonstrations.
    """
    d = reference.n_inputs
    if len(reference) == 0:
        raise NotFittedError("reference_step: the reference memory is empty")
    sa = np.asarray(s, dtype=float)
    if sa.shape != (d,) or reference.n_outputs != d:
        raise InputError(f"s: expected shape ({d},) for a {d} -> {d} reference, got {sa.shape}")
    ds, desired = np.empty(d), np.empty(d)
    r = reference
    st = kernels.reference_desired(
        r._X, r._Y, r._ids, r._n, r._wp, r._hp, sa, ds, desired, r._search()
    )
    if st < 0:
        raise InputError("s: contains NaN or inf")
    return ds, desired, st == 1


def warm_up() -> None:
    """Compile (or load from the on-disk cache) every kernel, on a tiny throwaway model.

    The first call of a numba kernel in a process costs milliseconds; a control loop calls
    this before its first step so that no step pays it. The index kernels (see
    ``LLR(index=...)``) are compiled when a model that can switch to the index is made, or
    before an index is first built, so a process whose memories stay small never pays for them.
    """
    ref = LLR(2, 2, k=2, periodic=[True, False]).add(np.eye(2), np.eye(2))
    inv = LLR(4, 1, k=2, n_max=3, periodic=[True, False, False, False])
    for i in range(4):
        inv.learn(np.full(4, float(i)), [float(i)])
    ref.predict(np.zeros((2, 2)))
    inv.query_and_learn(np.zeros(4), np.ones(4), [0.0])
    step = ControlStepper(ref, inv)
    step(np.zeros(2), np.ones(2), np.zeros(1))
    step(np.zeros(2), None, None)
    reference_step(ref, np.zeros(2))


_index_warm = False  # whether this process has compiled (or loaded) the index kernels


def _warm_index() -> None:
    """Compile (or load from the on-disk cache) the index kernels, once per process.

    Called when a model that can use the index is made (and before an index is first built),
    not by :func:`warm_up`: a process whose memories stay small never pays for them.
    """
    global _index_warm
    if _index_warm:
        return
    _index_warm = True  # first: the models below would call this again
    inv = LLR(4, 1, k=2, n_max=3, periodic=[True, False, False, False], index="kdtree")
    for i in range(4):
        inv.learn(np.full(4, float(i)), [float(i)])
    inv.predict(np.zeros(4))
    inv.predict(np.zeros((2, 4)))
    inv.neighbours(np.zeros(4))
    inv.query_and_learn(np.zeros(4), np.ones(4), [0.0])
    _warm_step(False, True)
    big_ref = LLR(2, 2, k=2, periodic=[True, False], index="kdtree").add(np.eye(2), np.eye(2))
    reference_step(big_ref, np.zeros(2))
    big_ref.add(np.zeros((1, 2)), np.zeros((1, 2)))  # into the built index


_steps_warm: set[tuple[bool, bool]] = set()  # (reference indexed, inverse indexed) compiled


def _warm_step(ref_index: bool, inv_index: bool) -> None:
    """Compile (or load) the fused control step for a reference and an inverse model searched
    through their index (True) or scanned (False), once per process and pair of kinds: each
    pair is its own compiled kernel (:mod:`mbi_cli.llr.search`)."""
    key = (bool(ref_index), bool(inv_index))
    if key in _steps_warm:
        return
    _steps_warm.add(key)  # first: the stepper below would call this again
    kind = {True: "kdtree", False: "scan"}
    ref = LLR(2, 2, k=2, periodic=[True, False], index=kind[key[0]]).add(np.eye(2), np.eye(2))
    inv = LLR(4, 1, k=2, n_max=3, periodic=[True, False, False, False], index=kind[key[1]])
    for i in range(4):
        inv.learn(np.full(4, float(i)), [float(i)])
    step = ControlStepper(ref, inv)
    step(np.zeros(2), np.ones(2), np.zeros(1))
    step(np.zeros(2), None, None)


class ControlStepper:
    """The model work of one control step of Algorithm 3, in one compiled call.

    ``ds = R(s)`` (see :func:`reference_step` for the reference guard); ``desired = wrap(s +
    ds)``; ``u = P^-1([s, ds])``; then, when ``prev_s`` is given, the inverse model learns
    ``([prev_s, wrap(s - prev_s)], prev_u)``. Identical to ``reference_step(reference, s)``
    followed by ``inverse.query_and_learn(...)`` (or ``inverse.predict_with_info`` without a
    previous transition), only faster: both searches share one pass over the inverse memory,
    and the models are bound once, so a call handles few arguments. The inverse model must
    have a bounded memory (``n_max``) and neither model may be replaced while stepping.
    Each model is searched through its index once it uses one (see ``LLR(index=...)``), else
    scanned: one compiled kernel either way (:mod:`mbi_cli.llr.search`).

    Parameters
    ----------
    reference : LLR, d -> d
    inverse : LLR, 2 d -> n_u, bounded (``n_max``)
    """

    def __init__(self, reference: LLR, inverse: LLR) -> None:
        d = reference.n_inputs
        if inverse.n_inputs != 2 * d or reference.n_outputs != d:
            raise InputError(
                f"ControlStepper: reference maps {d} -> {reference.n_outputs}, inverse takes "
                f"{inverse.n_inputs} inputs; expected d -> d and 2 d"
            )
        if inverse.n_max is None:
            raise InputError("ControlStepper: the inverse model needs a bounded memory (n_max)")
        self.reference, self.inverse = reference, inverse
        self._d, self._m = d, inverse.n_outputs
        self._shape = (d,)
        self._zero_u = np.zeros(inverse.n_outputs)
        self._ds = np.empty(d)
        # neither model will ever use an index (the reference does not change while stepping,
        # the inverse memory stays below its switch size): the plain fused scan every step
        self._scan_only = (
            inverse._index is None
            and inverse._index_at > inverse.n_max
            and reference._index is None
            and reference._index_at > len(reference)
        )
        if not self._scan_only:  # indexes that are due are built now, not in a step
            reference._ix()
            inverse._ix()
            # and the kernels of the kinds of search this stepper can meet compiled now: the
            # inverse switches to its index when its memory reaches the switch size
            ref_kind = reference._index is not None
            if inverse._index is None:
                _warm_step(ref_kind, False)
            if inverse._index is not None or inverse._index_at <= inverse.n_max:
                _warm_step(ref_kind, True)

    def __call__(self, s: np.ndarray, prev_s: np.ndarray | None, prev_u):
        """``(desired (d,), u (n_u,) unclipped, reference_guarded, inverse_guarded)``.

        Parameters
        ----------
        s : (d,) measured state
        prev_s : (d,) previous state, or None (first step of an episode: nothing to learn)
        prev_u : (n_u,) input applied in the previous step (ignored when ``prev_s`` is None)
        """
        ref, inv = self.reference, self.inverse
        if ref._n == 0 or inv._n == 0:
            raise NotFittedError(
                "ControlStepper: the reference and inverse memories must not be empty"
            )
        if s.shape != self._shape or (prev_s is not None and prev_s.shape != self._shape):
            raise InputError(f"s, prev_s: expected shape {self._shape}, got {s.shape}")
        learn = prev_s is not None
        if learn:
            ua = np.asarray(prev_u, dtype=float)
            if ua.shape != (self._m,):
                raise InputError(f"prev_u: expected shape ({self._m},), got {ua.shape}")
        else:
            prev_s, ua = s, self._zero_u
        desired = np.empty(self._d)
        u = np.empty(self._m)
        info = inv._info
        if self._scan_only:
            Sr, Si = ref._buf2, inv._buf2
        else:  # each model's index once it has reached its size (built now if due)
            Sr, Si = ref._search(), inv._search()
        n = kernels.control_step(
            ref._X, ref._Y, ref._ids, ref._n, ref._wp, ref._hp, Sr, inv._X, inv._Y, inv._eps,
            inv._ids, inv._n, inv._wp, inv._hp, Si, s, prev_s, ua, learn, inv._next_id, info,
            self._ds, desired, u,
        )  # fmt: skip
        if n < 0:
            LLR._raise_non_finite(s=s, prev_s=prev_s, prev_u=ua)
        if learn:
            inv._n = n
            inv._next_id += 1
            if inv.watch is not None:
                inv._watched(info[0])
        return desired, u, info[5] == 1.0, info[4] == 1.0
