"""The EdRo educational arm of the paper's Section V-B as an mbi plant: config section,
defaults, MuJoCo simulator, kinesthetic teacher, path metrics and plots, registered as
``plant.type: edro``.

The model is :mod:`mbi_cli.plants.edro.sim`, the teacher :mod:`mbi_cli.plants.edro.teacher`, the
metrics :mod:`mbi_cli.plants.edro.metrics` and plots :mod:`mbi_cli.plants.edro.plots`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.config import TeacherConfig
from mbi_cli.core.registry import PlantSpec, register
from mbi_cli.errors import ConfigError, DataFormatError, InputError
from mbi_cli.plants.edro.sim import (
    EdroArm,
    EdroInitialSpec,
    EdroParams,
    JointLimits,
    Obstacle,
    check_joint_limits,
    check_obstacle,
)
from mbi_cli.plants.rig import RigConfig, check_rig, resolve
from mbi_cli.plants.sensor import SensorConfig, noise_or_zeros
from mbi_cli.schema import (
    MAX_DURATION_S,
    Invalid,
    boolean,
    choice,
    got,
    integer,
    interval,
    list_of,
    number,
    section,
    setting,
    vector,
)

if TYPE_CHECKING:
    from pathlib import Path

    from mbi_cli.config import Config
    from mbi_cli.core.demo import Demo
    from mbi_cli.io.demos import DemoSet
    from mbi_cli.io.runs import RunLog
    from mbi_cli.schema import Context

__all__ = ["SPEC", "EdroPlantConfig", "EdroTeacherConfig"]


OBSTACLE_KEYS = ("center", "half_size", "appear_at_s")


def obstacles(value: Any) -> tuple[Obstacle, ...]:
    """A list of boxes ``{center: [x, y, z], half_size: [hx, hy, hz], appear_at_s: t}``."""
    if value is None:
        return ()
    if not isinstance(value, list):
        raise Invalid(
            "expected a list of boxes {center: [x, y, z], half_size: [hx, hy, hz], "
            f"appear_at_s: t}}, {got(value)}"
        )
    center = vector(3, number(), "numbers (m)")
    half = vector(3, number(0.0, lo_open=True), "numbers > 0 (m)")
    when = number(0.0)
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, dict):
            raise Invalid(f"item {i}: expected a mapping with keys {', '.join(OBSTACLE_KEYS)}")
        for key in item:
            if key not in OBSTACLE_KEYS:
                raise Invalid(
                    f"item {i}: unknown key {key!r} (expected one of: {', '.join(OBSTACLE_KEYS)})"
                )
        for key in ("center", "half_size"):
            if key not in item:
                raise Invalid(f"item {i}: missing key {key!r}")
        try:
            c = center(item["center"])
        except Invalid as exc:
            raise Invalid(f"item {i}: center: {exc}") from None
        try:
            h = half(item["half_size"])
        except Invalid as exc:
            raise Invalid(f"item {i}: half_size: {exc}") from None
        try:
            t = when(item.get("appear_at_s", 0.0))
        except Invalid as exc:
            raise Invalid(f"item {i}: appear_at_s: {exc}") from None
        out.append(Obstacle(center=c, half_size=h, appear_at_s=t))
    return tuple(out)


@dataclass(frozen=True)
class EdroParamsConfig:
    """Schema of ``plant.params`` for the EdRo arm (converted to :class:`EdroParams`).

    All are assumptions (the paper gives none); see :class:`EdroParams` for the meaning.
    """

    shoulder_height: float = setting(0.12, number(0.0))
    upper_arm_length: float = setting(0.30, number(0.0, lo_open=True))
    upper_arm_mass: float = setting(0.40, number(0.0, lo_open=True))
    upper_arm_radius: float = setting(0.02, number(0.0, lo_open=True))
    forearm_length: float = setting(0.25, number(0.0, lo_open=True))
    forearm_mass: float = setting(0.25, number(0.0, lo_open=True))
    forearm_radius: float = setting(0.015, number(0.0, lo_open=True))
    base_inertia: float = setting(5e-3, number(0.0, lo_open=True))
    gear_ratio: float = setting(100.0, number(0.0, lo_open=True))
    R: float = setting(2.2, number(0.0, lo_open=True))
    K: float = setting(0.0115, number(0.0, lo_open=True))
    rotor_inertia: float = setting(1e-6, number(0.0, lo_open=True))
    friction: float = setting(1e-3, number(0.0))
    g: float = setting(9.81, number(0.0, lo_open=True))

    __mbi_convert__ = staticmethod(lambda values: EdroParams(**values))


@dataclass(frozen=True)
class JointLimitsConfig:
    """Schema of ``plant.joint_limits`` (converted to :class:`JointLimits`), rad."""

    alpha: tuple[float, float] = setting((-2.5, 2.5), interval)
    delta: tuple[float, float] = setting((-1.5, 1.5), interval)
    phi: tuple[float, float] = setting((-2.5, 1.3), interval)

    __mbi_convert__ = staticmethod(lambda values: JointLimits(**values))


@dataclass(frozen=True)
class EdroPlantConfig:
    """The simulated EdRo arm (``plant.type: edro``; MuJoCo, see :mod:`mbi_cli.plants.edro.sim`).

    Attributes
    ----------
    type : "edro"
    params : EdroParams
        Geometry, masses, motors (assumptions).
    substeps : int
        RK4 steps per sampling period (10 at Ts = 0.05 s: 5 ms).
    sensor : SensorConfig
        The sensor model (:mod:`mbi_cli.plants.sensor`, the section every plant shares);
        velocities are always differenced (``velocity: difference``).
    rig : RigConfig
        Rig effects (:mod:`mbi_cli.plants.rig`, the section every plant shares): dry
        friction per joint (MuJoCo's frictionloss: no separate static torque), dead zone,
        input quantisation, period jitter.
    joint_limits : JointLimits
        Joint ranges, rad; demonstrations must stay within them.
    joint_stops : bool
        Whether the simulated joints have mechanical stops at the limits.
    obstacles : tuple of Obstacle
        Boxes (center, half_size m; appear_at_s s into each episode); each must lie within
        the arm's reach.
    """

    type: str = setting("edro", choice("edro"))
    params: EdroParams = section(EdroParamsConfig)
    substeps: int = setting(10, integer(1, 10_000))
    sensor: SensorConfig = section(SensorConfig)
    rig: RigConfig = section(RigConfig)
    joint_limits: JointLimits = section(JointLimitsConfig)
    joint_stops: bool = setting(True, boolean)
    obstacles: tuple[Obstacle, ...] = setting((), obstacles)


@dataclass(frozen=True)
class TiltedLoopConfig:
    """An ellipse in a tilted plane (``teacher.path.tilted_loop``).

    Attributes
    ----------
    center : (float, float, float)
        Centre, m (world frame: z up, the arm faces +x at alpha = 0).
    radii : (float, float)
        Semi-axes, m: sideways (along y) and forward (along x tilted up by tilt_deg).
    tilt_deg : float
        Tilt of the forward axis above the horizontal, degrees.
    """

    center: tuple[float, float, float] = setting(
        (0.28, 0.0, 0.30), vector(3, number(), "numbers (m)")
    )
    radii: tuple[float, float] = setting(
        (0.12, 0.10), vector(2, number(0.0, lo_open=True), "numbers > 0 (m)")
    )
    tilt_deg: float = setting(30.0, number(-90.0, 90.0))


@dataclass(frozen=True)
class CirclePathConfig:
    """A horizontal circle (``teacher.path.circle``).

    Attributes
    ----------
    center : (float, float, float)
        Centre, m.
    radius : float
        Radius, m.
    """

    center: tuple[float, float, float] = setting(
        (0.30, 0.0, 0.25), vector(3, number(), "numbers (m)")
    )
    radius: float = setting(0.08, number(0.0, lo_open=True))


#: The default waypoints: a figure-eight (Gerono lemniscate, 24 cm wide, lobes 6 cm high) in
#: the tilted loop's plane (centre (0.28, 0, 0.30), tilted 30 degrees), 16 points from the
#: right lobe's tip; it crosses itself at the centre. (assumed geometry)
FIGURE_EIGHT: tuple[tuple[float, float, float], ...] = (
    (0.280, 0.120, 0.300), (0.243, 0.111, 0.279), (0.228, 0.085, 0.270),
    (0.243, 0.046, 0.279), (0.280, 0.000, 0.300), (0.317, -0.046, 0.321),
    (0.332, -0.085, 0.330), (0.317, -0.111, 0.321), (0.280, -0.120, 0.300),
    (0.243, -0.111, 0.279), (0.228, -0.085, 0.270), (0.243, -0.046, 0.279),
    (0.280, 0.000, 0.300), (0.317, 0.046, 0.321), (0.332, 0.085, 0.330),
    (0.317, 0.111, 0.321),
)  # fmt: skip


@dataclass(frozen=True)
class WaypointsPathConfig:
    """Any closed path (``teacher.path.waypoints``): a periodic cubic spline through
    end-effector points, traversed at constant speed (see
    :class:`~mbi_cli.plants.edro.teacher.WaypointPath`).

    Attributes
    ----------
    points : tuple of (x, y, z)
        At least 3 points, m, in the order the hand visits them; the path closes from the
        last back to the first (which is where the hand starts). Each point and the spline
        between them must be within reach and the joint limits (errors name the waypoint).
        Default: a figure-eight in the tilted loop's plane.
    """

    points: tuple[tuple[float, float, float], ...] = setting(
        FIGURE_EIGHT, list_of(vector(3, number(), "numbers (m)"), "points [x, y, z] (m)", 3)
    )


@dataclass(frozen=True)
class EdroPathConfig:
    """The EdRo teacher's hand path (``teacher.path``; used only for ``plant.type: edro``).

    Attributes
    ----------
    kind : {"tilted_loop", "circle", "waypoints"}
        Which of the geometries below the hand follows.
    loops : float
        Times around the path in ``teacher.duration_s`` (a whole number closes the demo).
    ramp_s : float
        The hand's smooth speed-up from rest, s.
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    tilted_loop : TiltedLoopConfig
    circle : CirclePathConfig
    waypoints : WaypointsPathConfig
    """

    kind: str = setting("tilted_loop", choice("tilted_loop", "circle", "waypoints"))
    loops: float = setting(3.0, number(0.0, lo_open=True))
    ramp_s: float = setting(0.5, number(0.0))
    elbow: str = setting("up", choice("up", "down"))
    tilted_loop: TiltedLoopConfig = section(TiltedLoopConfig)
    circle: CirclePathConfig = section(CirclePathConfig)
    waypoints: WaypointsPathConfig = section(WaypointsPathConfig)


@dataclass(frozen=True)
class EdroTeacherConfig(TeacherConfig):
    """The arm's simulated hand: one kinesthetic demonstration along a closed path.

    Attributes
    ----------
    duration_s : float
        Length of the demonstration, s (10 s in the paper).
    seed : int
        Seed of the sensor noise.
    path : EdroPathConfig
        The hand's path.
    """

    duration_s: float = setting(10.0, number(0.0, MAX_DURATION_S, lo_open=True))
    path: EdroPathConfig = section(EdroPathConfig)


def validate(cfg: Config, ctx: Context) -> None:
    """Checks of an ``edro`` config: layout, sensor, obstacles, teacher path, start."""
    sys_, plant = cfg.system, cfg.plant
    n, m = sys_.n_state, sys_.n_input
    if (n, m) != (6, 3):
        raise ctx.error(
            ("plant", "type"),
            f"the EdRo arm has 6 states [alpha, alpha_dot, delta, delta_dot, phi, phi_dot] and "
            f"3 inputs, but system declares {n} and {m}",
        )
    if any(sys_.periodic):
        raise ctx.error(
            ("system", "periodic"),
            "the EdRo joint angles are not periodic (the joints have limits inside (-pi, pi)); "
            "expected all false",
        )
    noise = plant.sensor.noise_std
    if noise is not None and len(noise) != 3:
        raise ctx.error(
            ("plant", "sensor", "noise_std"),
            f"expected 3 values (one per joint angle, rad), got {len(noise)}",
        )
    if plant.sensor.velocity != "difference":
        raise ctx.error(
            ("plant", "sensor", "velocity"),
            "the EdRo arm measures joint angles only and differences them: expected "
            f"difference, got {plant.sensor.velocity!r}",
        )
    check_rig(plant.rig, 3, 3, ctx, {"static_friction": (
        "the arm's MuJoCo joints model dry friction as one torque (frictionloss: it holds a "
        "joint up to it, so static = Coulomb): give coulomb_friction only"
    )})  # fmt: skip
    for i, obstacle in enumerate(plant.obstacles):
        try:
            check_obstacle(obstacle, plant.params, f"item {i}")
        except InputError as exc:
            raise ctx.error(("plant", "obstacles"), str(exc)) from None
    path = cfg.teacher.path
    if path.ramp_s >= 2 * cfg.teacher.duration_s:
        raise ctx.error(
            ("teacher", "path", "ramp_s"),
            f"expected less than twice teacher.duration_s ({2 * cfg.teacher.duration_s:g} s), "
            f"got {path.ramp_s:g}",
        )
    # The demonstration must be feasible: within reach and the joint limits, no jumps.
    from mbi_cli.plants.edro.teacher import edro_path_from_config, record_edro_demos

    key = ("teacher", "path", path.kind) + (("points",) if path.kind == "waypoints" else ())
    try:
        record_edro_demos(
            plant.params,
            sys_.Ts,
            edro_path_from_config(cfg),
            duration=cfg.teacher.duration_s,
            loops=path.loops,
            ramp_s=path.ramp_s,
            elbow=path.elbow,  # type: ignore[arg-type]
            joint_limits=plant.joint_limits,
        )
    except InputError as exc:
        raise ctx.error(key, str(exc)) from None


def make_plant(config: Config) -> EdroArm:
    """The MuJoCo arm of ``config`` (its own initial draws: the episode's initial state)."""
    from mbi_cli.imitation.initial import InitialStates

    p, s = config.plant, config.system
    init = config.episode.initial
    if init.kind == "demo_start":
        centre = tuple(demo_start(config))
    elif init.state is not None:
        centre = init.state
    else:
        centre = None
    initial = (
        EdroInitialSpec(state=centre, spread=init.spread)
        if centre is not None and init.kind in ("state", "demo_start")
        else InitialStates(config).sample
    )
    return EdroArm(
        p.params,
        Ts=s.Ts,
        substeps=p.substeps,
        u_low=s.u_low,
        u_high=s.u_high,
        encoder_counts=p.sensor.encoder_counts,
        noise_std=noise_or_zeros(p.sensor, 3),
        delay_samples=p.sensor.delay_samples,
        velocity_filter_s=p.sensor.velocity_filter_s,
        joint_limits=p.joint_limits,
        joint_stops=p.joint_stops,
        obstacles=p.obstacles,
        initial=initial,
        rig=resolve(p.rig, "edro"),
    )


def record_demos(config: Config) -> list[Demo]:
    """One kinesthetic demonstration along ``teacher.path`` lasting ``teacher.duration_s``,
    through the plant's sensor model (noise seeded by ``teacher.seed``)."""
    from mbi_cli.plants.edro.teacher import edro_path_from_config, record_edro_demos

    t, s, p = config.teacher, config.system, config.plant
    try:
        return record_edro_demos(
            p.params,
            s.Ts,
            edro_path_from_config(config),
            duration=t.duration_s,
            loops=t.path.loops,
            ramp_s=t.path.ramp_s,
            elbow=t.path.elbow,  # type: ignore[arg-type]
            joint_limits=p.joint_limits,
            encoder_counts=p.sensor.encoder_counts,
            noise_std=noise_or_zeros(p.sensor, 3),
            delay_samples=p.sensor.delay_samples,
            velocity_filter_s=p.sensor.velocity_filter_s,
            seed=t.seed,
        )
    except InputError as exc:
        raise ConfigError(f"{config.source}: teacher.path: {exc}") from None


def demo_start(config: Config) -> np.ndarray:
    """The demonstration's first true state at rest (the path's start point), shape (6,)."""
    from mbi_cli.plants.edro.teacher import edro_teacher_start

    return edro_teacher_start(config)


def check_demos(demos: DemoSet, config: Config, path: str) -> None:
    """A demonstration outside the joint limits is refused."""
    for i, demo in enumerate(demos.demos):
        try:
            check_joint_limits(demo.state, config.plant.joint_limits, f"demo_{i:03d}")
        except InputError as exc:
            raise DataFormatError(f"{path}: {exc}") from None


def metrics(run: RunLog, demos: DemoSet | None, config: Config) -> dict | None:
    """Path metrics and each episode's success
    (:func:`mbi_cli.plants.edro.metrics.arm_metrics`: coverage of the demonstrated path,
    distance to it and pace; the criterion is in that module's docstring)."""
    from mbi_cli.plants.edro.metrics import arm_metrics

    if demos is None:
        raise DataFormatError(
            f"{run.source}: an arm run needs its demonstrations for the path metrics: give "
            "--demos FILE (or --use-run-paths to read the files the run log names)"
        )
    return arm_metrics(run, [d.state for d in demos.demos])


def table(arm: dict) -> Any:
    """The path metrics as a rich table."""
    from mbi_cli.plants.edro.metrics import arm_table

    return arm_table(arm)


def plots(run: RunLog, folder: Path, demos: DemoSet | None, config: Config) -> list[Path]:
    """Fig. 10 (joints, demonstration and imitation) and the 3-D end-effector paths."""
    from mbi_cli.plants.edro.plots import plot_arm

    return plot_arm(run, folder, demos)


def view_3d(states: np.ndarray, config: Config) -> dict[str, np.ndarray]:
    """The arm for the live view: its links (base, shoulder, elbow, end effector) and the
    end effector, per state (forward kinematics of the config's arm)."""
    from mbi_cli.plants.edro.sim import elbow_position, end_effector

    params = config.plant.params
    q = np.asarray(states, dtype=float)[:, 0::2]  # alpha, delta, phi
    ee, elbow = end_effector(q, params), elbow_position(q, params)
    base = np.zeros_like(ee)
    shoulder = np.broadcast_to(params.shoulder, ee.shape)
    return {"arm": np.stack([base, shoulder, elbow, ee], axis=1), "end_effector": ee[:, None]}


SPEC = register(
    PlantSpec(
        name="edro",
        section=EdroPlantConfig,
        make_plant=make_plant,
        description="EdRo educational arm, 3 joints (the paper's Section V-B), MuJoCo simulator",
        defaults={
            "system": {
                "name": "edro",
                "Ts": 0.05,
                "state_names": ["alpha", "alpha_dot", "delta", "delta_dot", "phi", "phi_dot"],
                "units": ["rad", "rad/s", "rad", "rad/s", "rad", "rad/s"],
                "periodic": [False] * 6,
                "input_names": ["u_alpha", "u_delta", "u_phi"],
                "input_units": ["V", "V", "V"],
                "u_low": [-12.0] * 3,
                "u_high": [12.0] * 3,
            },
            "reference": {"weights": [1.0, 0.5] * 3},
            "inverse": {"weights": [1.0, 0.5] * 3 + [5.0, 1.0] * 3},
            "episode": {"duration_s": 10.0, "initial": {"kind": "demo_start"}},
            "plant": {"sensor": {"velocity": "difference"}},  # no tachometer
        },
        teacher_section=EdroTeacherConfig,
        record_demos=record_demos,
        validate=validate,
        demo_start=demo_start,
        check_demos=check_demos,
        metrics=metrics,
        metrics_key="arm",
        summary_keys=(
            "ee_path_mean_m",
            "ee_path_p95_m",
            "ee_coverage",
            "ee_coverage_p95_m",
            "period_ratio",
        ),  # fmt: skip
        table=table,
        plots=plots,
        serial_protocol="edro-legacy",
        view_3d=view_3d,
    )
)
