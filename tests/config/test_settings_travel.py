"""A model file's settings against the config given later: every difference is reported.
Before: ``fit-reference --set reference.ridge=0.1`` then a plain ``imitate`` ran the reference
at the config's 1e-12 without a word."""

from __future__ import annotations

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.io.runs import read_run

SHORT = ["run.episodes=1", "episode.duration_s=0.5", "teacher.n_per_direction=1"]


def test_a_setting_the_config_changes_from_the_file_is_reported(tmp_path):
    fitted = load_config("pendulum", [*SHORT, "reference.ridge=0.1", "reference.k=12"])
    demos, ref = tmp_path / "demos.h5", tmp_path / "ref.h5"
    pipeline.record(fitted, demos)
    pipeline.fit_reference(demos, fitted, ref)
    plain = load_config("pendulum", [*SHORT, "reference.ridge=1e-12"])
    out = pipeline.imitate_files(plain, ref, tmp_path / "inv.h5", tmp_path / "run.h5")
    notes = [w for w in out.warnings if str(ref) in w]
    assert len(notes) == 2, out.warnings
    assert "reference.k: the file was written with 12, the config says 10" in notes[0]
    assert "reference.ridge: the file was written with 0.1, the config says 1e-12" in notes[1]
    assert all("the config's value is used" in n for n in notes)
    assert read_run(tmp_path / "run.h5").meta["warnings"][:2] == notes  # kept with the run

    # the inverse model the run left, reused with another k: said too; the same config: silent
    again = load_config("pendulum", [*SHORT, "reference.ridge=0.1", "reference.k=12"])
    out = pipeline.imitate_files(again, ref, tmp_path / "inv2.h5", tmp_path / "run2.h5",
                                 inverse_path=tmp_path / "inv.h5")  # fmt: skip
    assert [w for w in out.warnings if "was written with" in w] == []
    other = load_config("pendulum", [*SHORT, "reference.ridge=0.1", "reference.k=12",
                                     "inverse.k=20"])  # fmt: skip
    out = pipeline.imitate_files(other, ref, tmp_path / "inv3.h5", tmp_path / "run3.h5",
                                 inverse_path=tmp_path / "inv.h5")  # fmt: skip
    changed = [w for w in out.warnings if "was written with" in w]
    assert len(changed) == 1
    assert "inverse.k: the file was written with 15, the config says 20" in changed[0]


def test_a_setting_left_at_auto_takes_the_files_value_without_a_word(tmp_path):
    """``reference.ridge: auto`` (the shipped default) in the config given to imitate: the
    file's ridge is used, whether auto chose it or a number set it at fit time."""
    fitted = load_config("pendulum", [*SHORT, "reference.ridge=0.1"])
    demos, ref = tmp_path / "demos.h5", tmp_path / "ref.h5"
    pipeline.record(fitted, demos)
    pipeline.fit_reference(demos, fitted, ref)
    plain = load_config("pendulum", SHORT)
    assert plain.reference.ridge == "auto"
    out = pipeline.imitate_files(plain, ref, tmp_path / "inv.h5", tmp_path / "run.h5")
    assert [w for w in out.warnings if "was written with" in w] == []
    assert pipeline.load_reference(ref, plain).ridge == 0.1
