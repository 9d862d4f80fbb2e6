"""One definition of the rig's settings: every field of the runtime calibration and faults is
a config key that reaches them, every calibration key docs/protocols.md tells a rig user to
set is accepted, and a motor wired the other way round is corrected from the config (the
emulator's edro-legacy device over a real pseudo-terminal)."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError
from mbi_cli.hardware import Calibration, Emulator, Faults, from_config
from tests.standin import JointStandIn

from ..paths import ROOT

PROTOCOLS = ROOT / "docs" / "protocols.md"

# a value other than the default for every field of the runtime objects
CALIBRATION = {
    "offsets": [-30000.0, -1000.0, -32768.0, 0.0, 0.0, 0.0, -20000.0],
    "gains": [2e-4, -1e-4, 1e-4, 1.0, 1.0, 1.0, 5e-5],
    "joint_channels": [6, 1, 0],
    "actuator_channels": [5, 0, 2],
    "supply_voltage": 24.0,
    "command_limit": 0.3,
    "command_sign": [1, -1, 1],
    "max_speed": 20.0,
}
FAULTS = {
    "drop": 0.1,
    "corrupt_frames": 0.2,
    "corrupt_bytes": 0.01,
    "delay": 0.3,
    "delay_s": 0.05,
    "disconnect_after_s": 9.0,
    "seed": 17,
}


def _sets(prefix: str, values: dict) -> list[str]:
    return [f"{prefix}.{key}={json.dumps(value)}" for key, value in values.items()]


def _as_field(value):
    return tuple(value) if isinstance(value, list) else value


def test_every_calibration_field_is_reachable_from_the_config(tmp_path):
    fields = [f.name for f in dataclasses.fields(Calibration)]
    assert sorted(fields) == sorted(CALIBRATION)  # a new field needs a value here
    default = Calibration()
    via_set = from_config.calibration(load_config("edro", _sets("serial.calibration", CALIBRATION)))
    yaml = tmp_path / "rig.yaml"
    yaml.write_text(f"plant: {{type: edro}}\nserial:\n  calibration: {json.dumps(CALIBRATION)}\n")
    via_file = from_config.calibration(load_config(yaml))
    for name in fields:
        want = _as_field(CALIBRATION[name])
        assert getattr(default, name) != want, name  # the test value is not the default
        assert getattr(via_set, name) == want, name
        assert getattr(via_file, name) == want, name


def test_every_emulator_fault_is_reachable_from_the_config():
    fields = [f.name for f in dataclasses.fields(Faults)]
    assert sorted(fields) == sorted(FAULTS)
    emu = from_config.emulator(load_config("pendulum", _sets("emulator.faults", FAULTS)))
    try:
        for name in fields:
            assert getattr(Faults(), name) != FAULTS[name], name
            assert getattr(emu.faults, name) == FAULTS[name], name
    finally:
        emu.stop()


def _documented_calibration_keys() -> list[str]:
    """The keys of the EdRo paragraph of docs/protocols.md section 4 (what a rig user must
    configure), the ones outside the calibration named with their section."""
    text = PROTOCOLS.read_text()
    para = text.split("**EdRo arm (edro-legacy):**", 1)[1].split("\n\n", 1)[0]
    words = re.findall(r"`([A-Za-z_][A-Za-z0-9_.]*)`", para)
    return [w for w in words if "." not in w and w not in ("reset_pause_s",)]


def test_every_calibration_key_the_protocol_doc_names_is_accepted_and_applied():
    keys = _documented_calibration_keys()
    assert {"offsets", "gains", "command_sign", "max_speed", "command_limit"} <= set(keys)
    for key in keys:
        assert key in CALIBRATION, f"docs/protocols.md names serial.calibration.{key}"
        cfg = load_config("edro", _sets("serial.calibration", {key: CALIBRATION[key]}))
        assert getattr(from_config.calibration(cfg), key) == _as_field(CALIBRATION[key]), key


def test_a_calibration_that_does_not_fit_together_is_a_config_error():
    with pytest.raises(ConfigError, match=r"serial\.calibration: command_sign needs \+1 or -1"):
        load_config("edro", ["serial.calibration.command_sign=[1, -1]"])
    with pytest.raises(ConfigError, match=r"serial\.calibration\.command_sign: item 1: expected"):
        load_config("edro", ["serial.calibration.command_sign=[1, 2, 1]"])
    with pytest.raises(ConfigError, match=r"serial\.calibration: calibration offsets and gains"):
        load_config("edro", ["serial.calibration.gains=[1e-4, 1e-4]"])


def _shoulder_travel(rig: Calibration, host_overrides: list[str]) -> np.ndarray:
    """Drive the shoulder (joint 2) with +6 V for 8 periods through the emulator's legacy
    device wired as ``rig`` says; return each joint's travel, rad."""
    host = load_config("edro", host_overrides)
    sim = JointStandIn(Ts=host.system.Ts)
    with Emulator(sim, protocol="edro-legacy", calibration=rig) as emu:
        with from_config.open_serial_plant(host, f"serial:{emu.path}") as plant:
            s0, _ = plant.reset()
            for _ in range(8):
                s, _ = plant.step(np.array([0.0, 6.0, 0.0]))
    return s[0::2] - s0[0::2]


def test_a_motor_wired_the_other_way_round_is_corrected_by_command_sign():
    reversed_shoulder = ["serial.calibration.command_sign=[1, -1, 1]"]
    rig = from_config.calibration(load_config("edro", reversed_shoulder))  # the rig's wiring
    wrong = _shoulder_travel(rig, [])  # a host that does not know
    right = _shoulder_travel(rig, reversed_shoulder)  # the config says so
    assert wrong[1] < -0.05 and right[1] > 0.05  # +6 V turns the shoulder the positive way
    assert np.all(np.abs(wrong[[0, 2]]) < 1e-3) and np.all(np.abs(right[[0, 2]]) < 1e-3)
