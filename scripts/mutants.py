"""Mutation check: does a fast test catch each known-dangerous change to the library?

Each mutant is one small source edit (a regression a test suite must notice). For every
mutant the script copies the repository into a temporary directory, applies the edit to
the copy, runs the mutant's fast test files there (``pytest -m "not slow"``) and reports
whether any test failed ("caught") or all passed ("survived"). The real tree is only read:
every edit is made in the copy, which is deleted at the end, also on Ctrl-C. A run of the
unmutated copy comes first; when it fails, "caught" would mean nothing and the script stops.

Run from the repository root (not part of the default test run; a few minutes on 2 cores:
a mutant of a file with numba kernels clears the copy's numba cache and compiles anew)::

    python scripts/mutants.py                      # all mutants, the current tests
    python scripts/mutants.py --tests-from d98c8a8 # the same mutants against the tests of
                                                   # an older commit ("before" a fix)
    python scripts/mutants.py no-wrap gamma-swap   # some mutants only
    python scripts/mutants.py --list               # what each mutant changes

``--tests-from REV`` replaces the copy's ``tests/`` with ``git archive REV tests`` (the
library stays the working tree's); test files that do not exist at REV are left out. The
exit status is 1 when a mutant survived or an edit no longer applies (the source changed
under it: update the mutant), else 0.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# what the copy leaves out: VCS data, caches that belong to the real tree, outputs
IGNORE = shutil.ignore_patterns(
    ".git", ".pytest_cache", ".ruff_cache", ".hypothesis", "*.egg-info", "runs", "build", "dist"
)


@dataclass(frozen=True)
class Mutant:
    """One source edit and the fast test files that must catch it."""

    name: str
    what: str
    path: str  # relative to the repository root
    old: str  # must occur exactly once in the file
    new: str
    tests: tuple[str, ...]


MUTANTS = (
    Mutant(
        "no-wrap",
        "distances without the periodic wrap (plain |x - q| on angles)",
        "mbi_cli/llr/metric.py",
        "o[i] += wj * min(a, pj - a)",
        "o[i] += wj * a",
        ("tests/imitation/test_imitation.py", "tests/imitation/test_imitation_wrap.py"),
    ),
    Mutant(
        "learn-last-from-s",
        "_Controller._learn_pair learns [s, wrap(s - prev_s)] instead of [prev_s, ...]",
        "mbi_cli/imitation/loop.py",
        "self.inverse.learn(np.concatenate([y0, ds]), u)",
        "self.inverse.learn(np.concatenate([y1, ds]), u)",
        ("tests/imitation/test_imitation.py", "tests/imitation/test_loop_samples.py"),
    ),
    Mutant(
        "gamma-swap",
        "relevance update with gamma and (1 - gamma) swapped",
        "mbi_cli/llr/kernels.py",
        "eps[s] = gamma * eps[s] + (1.0 - gamma) * r2",
        "eps[s] = (1.0 - gamma) * eps[s] + gamma * r2",
        ("tests/llr/test_llr_relevance.py", "tests/llr/test_llr.py"),
    ),
    Mutant(
        "pd-d-on-reference",
        "tracker's D term on the desired velocity only, not desired minus measured",
        "mbi_cli/imitation/tracking.py",
        "desired[self.vel] - s[self.vel]",
        "desired[self.vel]",
        ("tests/imitation/test_tracking.py",),
    ),
    Mutant(
        "back-emf-k-over-r",
        "pendulum's back-EMF damping K/R instead of K^2/R",
        "mbi_cli/plants/pendulum/sim.py",
        "return self.b + self.K * self.K / self.R",
        "return self.b + self.K / self.R",
        ("tests/plants/test_pendulum_plant.py",),
    ),
    Mutant(
        "gain-k2-over-r",
        "pendulum's torque per volt K^2/R instead of K/R",
        "mbi_cli/plants/pendulum/sim.py",
        "return self.K / self.R",
        "return self.K * self.K / self.R",
        ("tests/plants/test_pendulum_plant.py",),
    ),
    Mutant(
        "no-passive-flag",
        "serial plant's step info without the 'passive' flag of the state frame",
        "mbi_cli/hardware/serial_plant.py",
        '            "passive": bool(sf.flags & ml.FLAG_PASSIVE),\n',
        "",
        ("tests/hardware/test_hw_recording.py",),
    ),
    Mutant(
        "rest-keep-extra",
        "rest_mask keeps one sample more than rest_keep at the start of each rest",
        "mbi_cli/imitation/preprocess.py",
        "mask[start + keep : stop] = False",
        "mask[start + keep + 1 : stop] = False",
        ("tests/imitation/test_preprocess_rests.py",),
    ),
    Mutant(
        "rest-min-plus-one",
        "a rest needs one still sample more than _REST_RUN (6, not 5)",
        "mbi_cli/imitation/preprocess.py",
        "if stop - start >= _REST_RUN:",
        "if stop - start > _REST_RUN:",
        ("tests/imitation/test_preprocess_rests.py",),
    ),
    Mutant(
        "rest-min-minus-one",
        "a rest needs one still sample fewer than _REST_RUN (4, not 5)",
        "mbi_cli/imitation/preprocess.py",
        "if stop - start >= _REST_RUN:",
        "if stop - start >= _REST_RUN - 1:",
        ("tests/imitation/test_preprocess_rests.py",),
    ),
    Mutant(
        "sweep-no-teacher-seed",
        "mbi sweep sets only run.seed from --seeds, not teacher.seed (same demos in every run)",
        "mbi_cli/sweep/__init__.py",
        'seed_keys = ["run.seed"] + (["teacher.seed"] if hasattr(base.teacher, "seed") else [])',
        'seed_keys = ["run.seed"]',
        ("tests/sweep/test_sweep_seeds.py",),
    ),
    Mutant(
        "lockstep-episode0-state",
        "lockstep's step queries the models at episode 0's state for every episode",
        "mbi_cli/imitation/lockstep.py",
        "        s = S[r]\n        st = kernels.control_step(",
        "        s = S[0]\n        st = kernels.control_step(",
        ("tests/imitation/test_lockstep_branches.py",),
    ),
    Mutant(
        "lockstep-ignore-done",
        "lockstep ignores a plant's info['done']: the episode runs on to the full length",
        "mbi_cli/imitation/recorder.py",
        'if info.get("done", False) and self.done < self.n_steps:',
        "if False:",
        ("tests/imitation/test_lockstep_branches.py",),
    ),
    Mutant(
        "lockstep-done-at-end",
        "lockstep marks plant_done also when the plant says done on the episode's last step",
        "mbi_cli/imitation/recorder.py",
        'if info.get("done", False) and self.done < self.n_steps:',
        'if info.get("done", False) and self.done <= self.n_steps:',
        ("tests/imitation/test_lockstep_branches.py",),
    ),
    Mutant(
        "lockstep-one-noise-seed",
        "lockstep resets every episode's plant with episode 0's seed (one sensor noise for all)",
        "mbi_cli/imitation/lockstep.py",
        "    for k, plant in enumerate(plants):\n        plant.reset(seed=plant_seed(seed, k))",
        "    for k, plant in enumerate(plants):\n        plant.reset(seed=plant_seed(seed, 0))",
        ("tests/imitation/test_lockstep_branches.py",),
    ),
    Mutant(
        "lockstep-error-uninterrupted",
        "lockstep ends an episode whose plant failed without marking it interrupted",
        "mbi_cli/imitation/lockstep.py",
        "interrupted[k], active[k] = True, False",
        "active[k] = False",
        ("tests/imitation/test_lockstep_branches.py",),
    ),
    Mutant(
        "lockstep-error-goes-on",
        "lockstep keeps stepping an episode after its plant failed (PlantError)",
        "mbi_cli/imitation/lockstep.py",
        "interrupted[k], active[k] = True, False",
        "interrupted[k] = True",
        ("tests/imitation/test_lockstep_branches.py",),
    ),
    Mutant(
        "no-free-space-check",
        "write_atomic without its free-space pre-check (writes until the disk is full)",
        "mbi_cli/storage/outputs.py",
        "if free is not None and free < len(data) + _SPARE_BYTES:",
        "if False:",
        ("tests/storage/test_outputs_space.py",),
    ),
)


def _copy_tree(dst: Path, tests_from: str | None) -> None:
    # copy2 keeps mtimes, so the numba cache copied along stays valid for unchanged files
    # (a mutated file gets a new mtime, and numba recompiles it)
    shutil.copytree(ROOT, dst, ignore=IGNORE)
    if tests_from is not None:
        shutil.rmtree(dst / "tests")
        tar = subprocess.run(
            ["git", "-C", str(ROOT), "archive", "--format=tar", tests_from, "tests"],
            check=True, capture_output=True,
        ).stdout  # fmt: skip
        with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
            tf.extractall(dst, filter="data")


def _apply(root: Path, m: Mutant) -> str | None:
    """Apply the edit in the copy; return why it could not be applied, or None."""
    f = root / m.path
    text = f.read_text()
    n = text.count(m.old)
    if n != 1:
        return f"the text to replace occurs {n} times in {m.path}"
    f.write_text(text.replace(m.old, m.new))
    if "@njit" in text:
        # numba's cache checks only a kernel's own file: a kernel that inlines code from the
        # mutated file (kernels.py and scan.py inline metric.py) would load its cached,
        # unmutated machine code, and the mutant would "survive" untested
        for cached in root.rglob("*.nb[ic]"):
            cached.unlink()
    return None


def _pytest(root: Path, files: list[str], first: bool) -> tuple[int, list[str], float, str]:
    """Run the fast tests of ``files`` in the copy: (exit code, failed test ids, s, tail)."""
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-q", "-m", "not slow", "-p", "no:cacheprovider",
           "-rfE", "--no-header", *(["-x"] if first else []), *files]  # fmt: skip
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    text = out.stdout + out.stderr
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", text, flags=re.M)
    return out.returncode, failed, wall, "\n".join(text.strip().splitlines()[-15:])


def _check_imports_copy(root: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(root))
    got = subprocess.run(
        [sys.executable, "-c", "import mbi_cli; print(mbi_cli.__file__)"],
        cwd=root, env=env, capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    if not Path(got).resolve().is_relative_to(root.resolve()):
        sys.exit(f"the copy imports mbi_cli from {got}, not from itself: cannot test mutants")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutants to run (default: all)")
    ap.add_argument("--tests-from", metavar="REV", help="use the tests/ of this git revision")
    ap.add_argument("-x", "--first", action="store_true", help="stop each run at its first failure")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    a = ap.parse_args(argv)
    w = max(len(m.name) for m in MUTANTS)  # the name column
    if a.list:
        for m in MUTANTS:
            print(f"{m.name:<{w}} {m.path}: {m.what}\n{'':<{w}} tests: {' '.join(m.tests)}")
        return 0
    unknown = set(a.names) - {m.name for m in MUTANTS}
    if unknown:
        ap.error(f"unknown mutant(s): {', '.join(sorted(unknown))} (see --list)")
    chosen = [m for m in MUTANTS if not a.names or m.name in a.names]

    rows = []
    with tempfile.TemporaryDirectory(prefix="mbi-mutants-") as tmp:
        base = Path(tmp) / "base"
        _copy_tree(base, a.tests_from)
        _check_imports_copy(base)
        label = f"tests of {a.tests_from}" if a.tests_from else "tests of the working tree"
        print(f"mutation run on a copy in {tmp} ({label})", flush=True)
        all_files = sorted({f for m in chosen for f in m.tests if (base / f).exists()})
        code, failed, wall, tail = _pytest(base, all_files, first=False)
        if code != 0:
            print(f"the unmutated copy fails its tests ({wall:.0f} s):\n{tail}")
            return 2
        print(f"unmutated: {len(all_files)} files pass ({wall:.0f} s)", flush=True)
        for m in chosen:
            work = Path(tmp) / m.name
            shutil.copytree(base, work)  # with the numba cache the baseline run left
            files = [f for f in m.tests if (work / f).exists()]
            why = _apply(work, m)
            if why is not None:
                rows.append((m, files, "NOT APPLIED", why, 0.0))
            elif not files:
                rows.append((m, files, "no tests", "", 0.0))
            else:
                code, failed, wall, tail = _pytest(work, files, a.first)
                if code == 0:
                    rows.append((m, files, "survived", "", wall))
                elif failed:
                    rows.append((m, files, "caught", ", ".join(failed), wall))
                else:  # pytest itself failed (collection, usage): show why
                    rows.append((m, files, f"error {code}", tail.splitlines()[-1], wall))
            print(f"  {m.name}: {rows[-1][2]} ({rows[-1][4]:.0f} s)", flush=True)
            shutil.rmtree(work)

    print(f"\n{'mutant':<{w}} {'result':<11} {'s':>4}  tests run -> failing tests")
    for m, files, result, detail, wall in rows:
        names = " ".join(Path(f).name for f in files) or "-"
        print(f"{m.name:<{w}} {result:<11} {wall:>4.0f}  {names}")
        if detail:
            for item in detail.split(", "):
                print(f"{'':<{w + 18}}-> {item.removeprefix('tests/')}")
    bad = [r for r in rows if r[2] != "caught"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
