"""``mbi plants`` and ``mbi config keys``: listings generated from the registry and schema."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest
import yaml

from mbi_cli.catalog import config_keys, plants
from mbi_cli.config import config_from_yaml_text
from mbi_cli.core import registry
from mbi_cli.errors import ConfigError
from mbi_cli.schema import choice, number, setting

from ..inproc import run_mbi


def _mbi(capsys, *argv) -> tuple[int, str, str]:
    return run_mbi(capsys, *argv, squash=False)


def _leaf(plain: dict, dotted: str):
    value = plain
    for part in dotted.split("."):
        assert isinstance(value, dict) and part in value, dotted
        value = value[part]
    return value


@pytest.mark.parametrize("plant", ["pendulum", "edro"])
def test_every_key_listed_is_a_key_of_the_config_with_its_default(plant):
    keys = config_keys(plant)
    cfg = config_from_yaml_text(f"plant: {{type: {plant}}}", source="<test>")
    plain = yaml.safe_load(cfg.to_yaml())
    names = [k.name for k in keys]
    assert len(names) == len(set(names)) > 80
    for k in keys:
        assert _leaf(plain, k.name) == json.loads(json.dumps(k.as_dict()["default"])), k.name

    # and nothing of the config is left out: every leaf of its YAML is listed
    def leaves(d, prefix=""):
        for key, v in d.items():
            name = f"{prefix}{key}"
            if isinstance(v, dict) and not any(n == name for n in names):
                yield from leaves(v, f"{name}.")
            else:
                yield name

    assert sorted(leaves(plain)) == sorted(names)


def test_keys_say_what_they_accept_their_unit_and_a_line_of_doc():
    keys = {k.name: k for k in config_keys("pendulum")}
    ts = keys["system.Ts"]
    assert ts.unit == "s" and ts.type.startswith("a number in [0.0001, 10]")
    assert ts.doc == "Sampling period, s, in [1e-4, 10]."
    assert keys["inverse.gamma"].type == "a number in (0, 1]"
    assert keys["inverse.gamma"].default == 0.9
    assert keys["inverse.replace"].type == "one of relevance, oldest, adaptive"
    assert keys["reference.guard"].type == "true or false"
    assert keys["plant.params.J"].unit == "kg m^2"  # from the simulator's own parameters
    assert keys["teacher.duration_s"].doc.startswith("Length of each demonstration, s")
    assert list(keys["system.state_names"].default) == ["alpha", "alpha_dot"]  # the plant's
    assert keys["plant.type"].default == "pendulum"
    assert "``" not in "".join(k.doc for k in keys.values())
    arm = {k.name: k for k in config_keys("edro")}
    assert arm["system.Ts"].default == 0.05 and arm["plant.type"].default == "edro"
    assert "plant.joint_limits.alpha" in arm and "plant.params.J" not in arm


def test_mbi_config_keys_prints_text_or_json_and_names_an_unknown_plant(capsys):
    code, out, err = _mbi(capsys, "config", "keys", "--plant", "edro")
    assert code == 0, err
    lines = out.splitlines()
    i = lines.index("system.Ts = 0.05  [s]")
    assert lines[i + 1].startswith("    a number in [0.0001, 10]")
    assert lines[i + 2] == "    Sampling period, s, in [1e-4, 10]."
    code, out, _ = _mbi(capsys, "config", "keys", "--json")
    rows = json.loads(out)
    assert {"name": "inverse.k", "type": "an integer >= 1", "default": 15, "unit": "",
            "doc": "Nearest neighbours per local fit."} in rows  # fmt: skip
    code, _, err = _mbi(capsys, "config", "keys", "--plant", "nope")
    assert code == 3 and "unknown plant type 'nope'" in err


@dataclass(frozen=True)
class _Section:
    type: str = setting("listedcart", choice("listedcart"))
    mass: float = setting(1.0, number(0.0, lo_open=True))


def test_mbi_plants_lists_every_plant_where_it_comes_from_and_its_layout(capsys):
    spec = registry.PlantSpec(
        name="listedcart", section=_Section, make_plant=lambda cfg: None,
        description="a cart for this test",
        defaults={"system": {"state_names": ["x", "v"], "input_names": ["f"]}},
    )  # fmt: skip
    registry.register(spec)
    try:
        rows = {p.name: p for p in plants()}
        code, out, err = _mbi(capsys, "plants")
    finally:
        registry._registered.pop("listedcart")
    assert code == 0, err
    assert rows["pendulum"].origin == "built in (mbi_cli.plants.pendulum.spec)"
    assert rows["pendulum"].state_names == ("alpha", "alpha_dot")
    assert rows["edro"].input_names == ("u_alpha", "u_delta", "u_phi")
    assert rows["listedcart"].origin == f"registered by {__name__}"
    lines = out.splitlines()
    i = lines.index(f"listedcart: registered by {__name__}")
    assert lines[i + 1 : i + 3] == ["    a cart for this test", "    states: x, v; inputs: f"]
    assert "pendulum: built in (mbi_cli.plants.pendulum.spec)" in lines
    with pytest.raises(ConfigError):
        config_keys("listedcart")  # unregistered again
