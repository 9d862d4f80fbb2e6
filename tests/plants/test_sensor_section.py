"""One ``plant.sensor`` section for every plant: the same keys, the same meaning of off, so a
setting carries across plants; the older pendulum spellings are still read, with a note."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from mbi_cli.cli import main
from mbi_cli.config import config_from_yaml_text, load_config
from mbi_cli.errors import ConfigError
from mbi_cli.plants import make_plant, record_demos
from mbi_cli.plants.edro.spec import EdroPlantConfig
from mbi_cli.plants.pendulum.spec import PendulumPlantConfig
from mbi_cli.plants.sensor import SensorConfig
from mbi_cli.schema import ConfigDeprecationWarning


def _sensor_schema(section: type) -> type:
    (f,) = [f for f in dataclasses.fields(section) if f.name == "sensor"]
    return f.metadata["section"]


def test_every_plant_with_a_sensor_shares_the_one_section():
    assert _sensor_schema(PendulumPlantConfig) is SensorConfig
    assert _sensor_schema(EdroPlantConfig) is SensorConfig


@pytest.mark.parametrize("name", ["pendulum", "edro"])
def test_the_same_keys_set_the_same_stages_on_every_plant(name):
    sets = ["plant.sensor.delay_samples=1", "plant.sensor.velocity_filter_s=0.1"]
    if name == "pendulum":
        sets.append("plant.sensor.velocity=difference")  # the filter acts on differences
    plant = make_plant(load_config(name, sets))
    off = make_plant(load_config(name))  # null filter, no delay: the raw measurement
    if name == "pendulum":
        assert (plant.delay_steps, plant.velocity_filter_s) == (1, 0.1)
        assert (off.delay_steps, off.velocity_filter_s) == (0, 0.0)  # the plant: 0 = none
    else:
        assert (plant.sensor.delay_samples, plant.sensor.velocity_filter_s) == (1, 0.1)
        assert (off.sensor.delay_samples, off.sensor.velocity_filter_s) == (0, None)
    assert load_config(name).plant.sensor.velocity_filter_s is None


def test_the_old_pendulum_spellings_are_read_with_a_note_and_give_the_same_numbers():
    old = "plant: {sensor: {velocity: difference, velocity_filter_s: 0, delay_steps: 1}}\n"
    new = "plant: {sensor: {velocity: difference, velocity_filter_s: null, delay_samples: 1}}\n"
    teach = ["teacher.n_per_direction=1"]
    with pytest.warns(ConfigDeprecationWarning) as notes:
        cfg_old = config_from_yaml_text(old, source="old.yaml", overrides=teach)
    text = [str(n.message) for n in notes]
    assert any(t.startswith("old.yaml: plant.sensor.delay_steps: now called delay_samples")
               for t in text), text  # fmt: skip
    assert any("old.yaml: plant.sensor.velocity_filter_s: 0 (no filter) is now null" in t
               for t in text), text  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigDeprecationWarning)  # the new spelling: no note
        cfg_new = config_from_yaml_text(new, source="new.yaml", overrides=teach)
    assert dataclasses.replace(cfg_old, source="x") == dataclasses.replace(cfg_new, source="x")
    for a, b in zip(record_demos(cfg_old), record_demos(cfg_new), strict=True):
        np.testing.assert_array_equal(a.state, b.state)


def test_an_old_spelling_given_by_set_beats_the_files_new_one():
    with pytest.warns(ConfigDeprecationWarning, match=r"--set plant\.sensor\.delay_steps=2"):
        cfg = load_config("pendulum", ["plant.sensor.delay_steps=2"])  # the file: delay_samples 0
    assert cfg.plant.sensor.delay_samples == 2
    with pytest.warns(ConfigDeprecationWarning), pytest.raises(ConfigError) as exc:
        load_config("pendulum", ["plant.sensor.delay_steps=-1"])
    assert "--set plant.sensor.delay_steps=-1" in str(exc.value)  # the origin the user typed
    with pytest.raises(ConfigError, match="delay_steps: the old name of delay_samples: give only"):
        config_from_yaml_text("plant: {sensor: {delay_steps: 1, delay_samples: 1}}")


def test_the_command_line_prints_the_note_in_one_line(tmp_path, capsys):
    main(["record", "-c", "pendulum", "--set", "teacher.n_per_direction=1", "--set",
          "plant.sensor.delay_steps=1", "--out", str(tmp_path / "d.h5")])  # fmt: skip
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("note: --set plant.sensor.delay_steps=1"), err
    assert (tmp_path / "d.h5").is_file()
