"""Robot descriptions (``robots/<model>.toml``): geometry, limits, sensors, gains.

A description says what a robot *is*, including its ``[capabilities]`` (the
tools a behaviour may need: ``bucket = { capacity = 10 }``, ``drill = {}``); a
mission says where it starts and what it may do. Descriptions are looked up by
model name along a search path, so a user can add models without touching the
installed package:

1. the directories in ``CAMS_ROBOT_PATH`` (``os.pathsep``-separated);
2. ``robots/`` beside the mission's folder (``missions/x.toml`` → ``robots/``);
3. the descriptions shipped with CAMS.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cams.config.data import shipped
from cams.config.schema import POSITIVE, Problems, load, read_toml, spec


@dataclass(frozen=True, kw_only=True)
class Geometry:
    """Wheel radius r_w, track width d_w (paper eq. 2), mass and footprint."""

    wheel_radius: float = spec(**POSITIVE, doc="r_w, m")
    track_width: float = spec(**POSITIVE, doc="d_w, m")
    mass: float = spec(**POSITIVE, doc="kg")
    footprint_radius: float = spec(**POSITIVE, doc="m; the roughness radius R")


@dataclass(frozen=True, kw_only=True)
class Limits:
    """The dynamic limits (3) and the terrain the robot can cross."""

    v_max: float = spec(**POSITIVE, doc="m/s")
    omega_max: float = spec(**POSITIVE, doc="rad/s")
    a_max: float = spec(**POSITIVE, doc="m/s^2")
    gamma_max: float = spec(**POSITIVE, doc="rad/s^2")
    max_slope: float = spec(**POSITIVE, doc="rise over run, |k|")
    max_roughness: float = spec(**POSITIVE, doc="m; the ground clearance")


@dataclass(frozen=True, kw_only=True)
class Safety:
    """Safe speeds: v_I near prohibited space, omega_I on rough patches."""

    v_safe: float = spec(**POSITIVE, doc="v_I, m/s")
    omega_safe: float = spec(**POSITIVE, doc="omega_I, rad/s")
    rough_patch: float = spec(0.5, min=0.0, max=1.0, doc="fraction of max_roughness")
    separation: float = spec(0.5, min=0.0, doc="m kept between its surface and a teammate's")


@dataclass(frozen=True, kw_only=True)
class Sensor:
    """The range sensor that reveals obstacles missing from the prior map."""

    range: float = spec(**POSITIVE, doc="m")
    fov_deg: float = spec(360.0, min=0.0, max=360.0, min_exclusive=True, doc="degrees")


@dataclass(frozen=True, kw_only=True)
class GoalTolerance:
    """How close the measured pose must come to the goal for PP to report it arrived."""

    xy: float = spec(0.05, **POSITIVE, doc="m")
    yaw_deg: float = spec(2.0, **POSITIVE, doc="degrees; counts when the goal has a heading")


@dataclass(frozen=True, kw_only=True)
class Tracking:
    """Gains of the tracking law (7): c1 damping, c2 gain; the goal tolerance."""

    c1: float = spec(**POSITIVE)
    c2: float = spec(**POSITIVE)
    control_rate: float = spec(50.0, **POSITIVE, doc="Hz")
    goal_tolerance: GoalTolerance = spec(factory=GoalTolerance)


@dataclass(frozen=True, kw_only=True)
class Power:
    """Energy per step: m g D (C_rr(phi) cos a + sin a) / eta (DESIGN §3)."""

    rolling_resistance: float = spec(min=0.0, doc="C_rr on smooth ground")
    roughness_gain: float = spec(min=0.0, doc="added C_rr per metre of roughness")
    efficiency: float = spec(min=0.0, max=1.0, min_exclusive=True, doc="eta")
    idle_power: float = spec(0.0, min=0.0, doc="W drawn while standing")


@dataclass(frozen=True, kw_only=True)
class Battery:
    """What the robot runs on: drained by the ``[power]`` model, refilled at a charger."""

    capacity: float = spec(**POSITIVE, doc="kJ stored when full")
    reserve: float = spec(0.1, min=0.0, max=1.0, doc="state of charge never planned into")
    charge_power: float = spec(**POSITIVE, doc="kW a charger puts in")
    recharge_to: float = spec(0.9, min=0.0, max=1.0, min_exclusive=True, doc="charge to this")


@dataclass(frozen=True, kw_only=True)
class Body:
    """Errors and noise of the simulated body, for robustness tests."""

    wheel_radius_error: float = spec(0.0, min=-0.5, max=0.5, doc="fraction")
    track_width_error: float = spec(0.0, min=-0.5, max=0.5, doc="fraction")
    wheel_speed_noise: float = spec(0.0, min=0.0, doc="rad/s, std dev")
    pose_noise: float = spec(0.0, min=0.0, doc="m, std dev (heading: this / track width)")
    slip: float = spec(0.0, min=0.0, max=1.0, doc="fraction lost per unit roughness")


@dataclass(frozen=True, kw_only=True)
class RobotModel:
    """One robot description."""

    name: str = spec()
    description: str = spec("")
    geometry: Geometry = spec()
    limits: Limits = spec()
    safety: Safety = spec()
    sensor: Sensor = spec()
    tracking: Tracking = spec()
    power: Power = spec()
    body: Body = spec(factory=Body)
    battery: Battery | None = spec(None, doc="none: it never runs down")
    capabilities: dict[str, dict[str, Any]] = spec(
        factory=dict,
        compare=False,  # no motion depends on it; models stay hashable for the planning caches
        doc="what the robot can do: name → table, e.g. bucket = { capacity = 10 }",
    )


def load_robot_model(path: str | Path) -> RobotModel:
    """Load one description file; raise ValidationError listing every problem."""
    problems = Problems(path)
    table = read_toml(Path(path), problems)
    model = load(RobotModel, table, "", problems) if table is not None else None
    if model is not None:
        if model.safety.v_safe > model.limits.v_max:
            problems.add("safety.v_safe", f"expected at most limits.v_max ({model.limits.v_max:g})")
        if model.safety.omega_safe > model.limits.omega_max:
            problems.add(
                "safety.omega_safe",
                f"expected at most limits.omega_max ({model.limits.omega_max:g})",
            )
        _check_battery(model, problems)
    problems.raise_if_any()
    assert model is not None
    return model


def _check_battery(model: RobotModel, problems: Problems) -> None:
    """A reserve below the charge it recharges to, and a charger that outruns idle power."""
    b = model.battery
    if b is None:
        return
    if b.reserve >= b.recharge_to:
        problems.add(
            "battery.reserve",
            f"expected less than battery.recharge_to ({b.recharge_to:g}), found {b.reserve:g}",
        )
    if b.charge_power * 1000.0 <= model.power.idle_power:
        problems.add(
            "battery.charge_power",
            f"expected more than power.idle_power ({model.power.idle_power:g} W), "
            f"found {b.charge_power * 1000.0:g} W",
        )


def search_path(mission_file: str | Path | None = None) -> list[Path]:
    """Directories searched for ``<model>.toml``, first match wins."""
    dirs = [Path(p) for p in os.environ.get("CAMS_ROBOT_PATH", "").split(os.pathsep) if p]
    if mission_file is not None:
        dirs.append(Path(mission_file).resolve().parent.parent / "robots")
    dirs.append(shipped("robots"))
    return dirs


def available_models(mission_file: str | Path | None = None) -> dict[str, Path]:
    """Model name → description file, honouring the search-path order."""
    found: dict[str, Path] = {}
    for directory in search_path(mission_file):
        if directory.is_dir():
            for file in sorted(directory.glob("*.toml")):
                found.setdefault(file.stem, file)
    return found
