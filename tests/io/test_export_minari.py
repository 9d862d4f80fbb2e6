"""``mbi export --format minari`` (issue 20): demonstrations out as a Minari dataset, written
with Minari itself, in a folder or in Minari's local data path (``minari:ID``); Minari's own
reader sees the states as observations and one empty action per step; ``mbi import`` reads it
back bit for bit (directions too); an existing dataset is replaced only with --force, another
folder never; a dataset at another Ts or without a config's state is one line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import DataFormatError, InputError, OutputError
from mbi_cli.io.demos import read_demos, write_demos
from mbi_cli.io.importers import import_demos

from ..inproc import run_mbi
from ..paths import PENDULUM_CONFIG, PENDULUM_DEMOS

minari = pytest.importorskip("minari")
from minari.namespace import list_local_namespaces  # noqa: E402 - after the skip


def _same(a, b) -> None:
    assert len(a.demos) == len(b.demos)
    for x, y in zip(a.demos, b.demos, strict=True):
        np.testing.assert_array_equal(x.state, y.state)
        np.testing.assert_array_equal(x.t, y.t)
        assert x.direction == y.direction


def test_export_to_minari_s_data_path_reads_back_bit_for_bit(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "root"))
    code, out, err = run_mbi(capsys, "export", PENDULUM_DEMOS, "-o", "minari:mbi/pendulum-v0")
    assert code == 0, err
    assert "wrote" in out
    demos = read_demos(PENDULUM_DEMOS)
    # Minari's own view: found by id, states as observations, an empty action per step
    assert "mbi/pendulum-v0" in minari.list_local_datasets()
    assert "mbi" in list_local_namespaces()
    ds = minari.load_dataset("mbi/pendulum-v0")
    assert ds.total_episodes == len(demos.demos)
    assert ds.total_steps == sum(len(d.t) - 1 for d in demos.demos)
    for episode, demo in zip(ds.iterate_episodes(), demos.demos, strict=True):
        np.testing.assert_array_equal(episode.observations, demo.state)
        assert episode.actions.shape == (len(demo.t) - 1, 0)
        assert not episode.terminations.any() and episode.truncations[-1]
        assert not episode.rewards.any()
    assert ds.spec.env_spec is None  # the observations are mbi's states, not an env's
    back = import_demos("minari:mbi/pendulum-v0", load_config(PENDULUM_CONFIG))
    _same(back, demos)


def test_a_folder_is_replaced_only_with_force_and_only_a_dataset(tmp_path, capsys):
    cfg = load_config(PENDULUM_CONFIG)
    out = tmp_path / "pendulum-demos"
    code, _, err = run_mbi(capsys, "export", PENDULUM_DEMOS, "-o", out, "--format", "minari")
    assert code == 0, err
    assert (out / "data" / "metadata.json").is_file()
    assert minari.MinariDataset(out / "data").spec.dataset_id == "pendulum-demos-v0"
    notes: list[str] = []
    _same(import_demos(out, cfg, notes=notes), read_demos(PENDULUM_DEMOS))
    assert any("written by mbi export" in n for n in notes)
    code, _, err = run_mbi(capsys, "export", PENDULUM_DEMOS, "-o", out, "--format", "minari")
    assert code == 5 and "exists already" in err
    two = tmp_path / "two.h5"
    demos = read_demos(PENDULUM_DEMOS)
    write_demos(two, dataclasses.replace(demos, demos=demos.demos[:2]))
    code, _, err = run_mbi(capsys, "export", two, "-o", out, "--format", "minari", "--force")
    assert code == 0, err
    assert len(import_demos(out, cfg).demos) == 2
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(OutputError, match="is not a Minari dataset folder"):
        pipeline.export_demos_file(PENDULUM_DEMOS, mine, fmt="minari", overwrite=True)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_bad_id_another_ts_or_a_missing_state_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "root"))
    with pytest.raises(InputError, match=r"expected minari:\(namespace/\)name-vN"):
        pipeline.export_demos_file(PENDULUM_DEMOS, "minari:no version")
    out = pipeline.export_demos_file(PENDULUM_DEMOS, tmp_path / "ds", fmt="minari")
    other_ts = load_config(PENDULUM_CONFIG, ["system.Ts=0.02"])
    with pytest.raises(DataFormatError, match=r"Ts = 0.03 s .* system.Ts is 0.02 s"):
        import_demos(out, other_ts)
    # a dataset whose mbi metadata lacks a state the config needs
    ds = minari.MinariDataset(out / "data")
    meta = dict(ds.storage.metadata["mbi"], state_names=["alpha", "beta"])
    ds.storage.update_metadata({"mbi": meta})
    with pytest.raises(DataFormatError, match=r"need \['alpha_dot'\] too"):
        import_demos(out, load_config(PENDULUM_CONFIG))
