"""Bring your own robot: a plant defined here, in the test suite only, runs the whole product
(record -> fit-reference -> imitate -> evaluate) through one registration; and the core
imports and names no plant."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import TeacherConfig, config_from_yaml_text
from mbi_cli.core import registry
from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError
from mbi_cli.schema import choice, number, setting

from .. import unregistered
from ..paths import ROOT


class Cart:
    """A cart on a rail pushed through a first-order actuator: state [x m, v m/s, f N].

    x' = v, v' = (f - c v) / m, f' = (u - f) / tau; Euler substeps (exact enough here).
    """

    state_names = ("x", "v", "f")
    units = ("m", "m/s", "N")
    input_names, input_units = ("u",), ("N",)
    n_state, n_input = 3, 1

    def __init__(self, m, c, tau, Ts, u_low, u_high, initial):
        self.m, self.c, self.tau, self.Ts = m, c, tau, Ts
        self.periodic = np.zeros(3, dtype=bool)
        self.u_low, self.u_high = np.array([u_low]), np.array([u_high])
        self.initial = initial
        self._rng = np.random.default_rng(0)
        self._s = np.zeros(3)

    def reset(self, *, seed=None, state=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._s = np.array(self.initial(self._rng) if state is None else state, dtype=float)
        return self._s.copy(), {}

    def step(self, u):
        u = float(np.asarray(u).reshape(-1)[0])
        uc = min(max(u, self.u_low[0]), self.u_high[0])
        x, v, f = self._s
        h = self.Ts / 20
        for _ in range(20):
            x, v, f = x + h * v, v + h * (f - self.c * v) / self.m, f + h * (uc - f) / self.tau
        self._s = np.array([x, v, f])
        return self._s.copy(), {"saturated": uc != u}


@dataclass(frozen=True)
class CartSection:
    type: str = setting("testcart", choice("testcart"))
    mass: float = setting(1.0, number(0.0, lo_open=True))
    friction: float = setting(0.5, number(0.0))
    tau: float = setting(0.1, number(0.0, lo_open=True))


@dataclass(frozen=True)
class CartTeacher(TeacherConfig):
    target: float = setting(1.0, number(-10.0, 10.0))


def _make(config):
    from mbi_cli.imitation.initial import InitialStates

    p, s = config.plant, config.system
    return Cart(p.mass, p.friction, p.tau, s.Ts, s.u_low[0], s.u_high[0],
                InitialStates(config).sample)  # fmt: skip


def _teach(config) -> list[Demo]:
    """A PD hand moves the cart from near -1 to the target, 6 times."""
    plant, t = _make(config), config.teacher
    rng = np.random.default_rng(t.seed)
    n = int(round(t.duration_s / config.system.Ts))
    demos = []
    for i in range(6):
        s, _ = plant.reset(state=[-1.0 + rng.uniform(-0.1, 0.1), 0.0, 0.0])
        states = [s]
        for _ in range(n):
            u = 4.0 * (t.target - s[0]) - 3.0 * s[1]
            s, _ = plant.step(u)
            states.append(s)
        demos.append(Demo(np.arange(n + 1) * config.system.Ts, np.array(states), "", f"pd:{i}"))
    return demos


SPEC = registry.PlantSpec(
    name="testcart",
    section=CartSection,
    make_plant=_make,
    description="a cart through a lagging actuator (test suite only)",
    defaults={
        "system": {"Ts": 0.05, "state_names": ["x", "v", "f"], "units": ["m", "m/s", "N"],
                   "u_low": [-5.0], "u_high": [5.0], "input_names": ["u"]},
        "reference": {"weights": [1.0, 0.5, 0.5]},
        "inverse": {"weights": [1.0, 0.5, 0.5, 5.0, 5.0, 5.0], "k": 10},
        "episode": {"duration_s": 4.0, "initial": {"kind": "state", "state": [-1.0, 0.0, 0.0]}},
        "success": {"kind": "bands", "bands": {"x": [0.9, 1.1]}, "hold_s": 1.0},
        "teacher": {"duration_s": 4.0},
    },
    teacher_section=CartTeacher,
    record_demos=_teach,
)  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def registered():
    registry.register(SPEC, replace=True)
    yield
    registry._registered.pop("testcart", None)


def test_a_new_plant_runs_the_whole_product(tmp_path):
    cfg = config_from_yaml_text("plant:\n  type: testcart\nrun:\n  episodes: 5\n", "cart.yaml")
    assert cfg.system.n_state == 3 and cfg.teacher.target == 1.0
    pipeline.record(cfg, tmp_path / "demos.h5")
    rep = pipeline.fit_reference(tmp_path / "demos.h5", cfg, tmp_path / "ref.h5")
    assert rep.n_demos == 6 and set(rep.loo_rmse) == {"x", "v", "f"}
    pipeline.imitate_files(cfg, tmp_path / "ref.h5", tmp_path / "inv.h5", tmp_path / "run.h5")
    result, plots = pipeline.evaluate(
        tmp_path / "run.h5", tmp_path / "plots", tmp_path / "demos.h5"
    )
    s = result["summary"]
    assert s["success_criterion"] == {"bands": {"x": [0.9, 1.1]}, "hold_s": 1.0}
    assert s["success_rate"] >= 0.8, [e["success"] for e in result["episodes"]]
    assert result["plant"] == "testcart"
    assert {p.name for p in plots} >= {"phase_plane.png", "learning_curve.png"}


def test_a_library_plant_object_is_used_as_it_is(tmp_path):
    """pipeline functions accept a Plant object in place of a spec string."""
    cfg = config_from_yaml_text("plant:\n  type: testcart\nrun:\n  episodes: 2\n", "cart.yaml")
    pipeline.record(cfg, tmp_path / "demos.h5")
    pipeline.fit_reference(tmp_path / "demos.h5", cfg, tmp_path / "ref.h5")
    mine = _make(cfg)
    out = pipeline.imitate_files(cfg, tmp_path / "ref.h5", tmp_path / "inv.h5",
                                 tmp_path / "run.h5", plant_spec=mine)  # fmt: skip
    assert out.run.meta["plant"] == "object:Cart"
    assert math.isclose(mine._s[0], out.run.episodes[-1].state[-1][0])


def test_unknown_and_misregistered_plants_are_clear_errors():
    name = unregistered.plant_type()  # never one an installed plugin may provide
    with pytest.raises(ConfigError, match=f"unknown plant type '{name}'.*testcart"):
        config_from_yaml_text(f"plant:\n  type: {name}\n")
    with pytest.raises(Exception, match="already registered"):
        registry.register(registry.PlantSpec("testcart", CartSection, _make))


# -- the core names no plant ---------------------------------------------------------------

CORE = [
    "mbi_cli/schema.py", "mbi_cli/pipeline.py",
    "mbi_cli/signals.py", "mbi_cli/launch.py", "mbi_cli/errors.py",
    *sorted(str(p.relative_to(ROOT))
            for d in ("core", "storage", "config", "llr", "imitation", "io", "evaluate", "sweep",
                      "cli")
            for p in (ROOT / "mbi_cli" / d).rglob("*.py")),
]  # fmt: skip
PLANT_WORDS = ("pendulum", "edro", "alpha", "mujoco", "gymnasium")


def test_importing_the_core_imports_no_plant():
    modules = [m[:-3].replace("/", ".").removesuffix(".__init__") for m in CORE]
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print('\\n'.join(sorted(sys.modules)))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    loaded = r.stdout.split()
    bad = [m for m in loaded if m.startswith(("mbi_cli.plants.", "mujoco",
                                              "gymnasium"))]  # fmt: skip
    assert bad == [], bad


def _names_and_compared_strings(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            yield node.id
        elif isinstance(node, ast.Attribute):
            yield node.attr
        elif isinstance(node, ast.arg):
            yield node.arg
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            yield node.name
        elif isinstance(node, ast.Compare):  # plant.type == "edro" is naming a plant
            for c in (node.left, *node.comparators):
                if isinstance(c, ast.Constant) and isinstance(c.value, str):
                    yield c.value
        elif isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant):
            if isinstance(node.slice.value, str):  # state["alpha"], result["arm"]
                yield node.slice.value


@pytest.mark.parametrize("path", CORE)
def test_core_code_names_no_plant_or_plant_state(path):
    tree = ast.parse((ROOT / path).read_text())
    hits = sorted({w for w in _names_and_compared_strings(tree)
                   if any(p in w.lower() for p in PLANT_WORDS)})  # fmt: skip
    assert hits == [], f"{path} names {hits}"
