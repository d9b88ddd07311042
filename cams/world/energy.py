"""Energy of one grid step, P(φ, k) of the path cost (4): a pluggable model.

The planner only needs a callable that maps the step's roughness φ, signed
slope k and 3-D length D (arrays of one shape) to a non-negative energy. The
default is the physics of a wheeled robot rolling up or down a slope; a user
may pass any other :class:`EnergyModel` to
:func:`cams.planning.edge_costs_from_terrain`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from cams.config.robot_model import RobotModel

GRAVITY = 9.81  # m/s^2


class EnergyModel(Protocol):
    """P(φ, k): energy (J, or any unit the weights α₁, α₂ balance) of one step."""

    def __call__(self, phi: np.ndarray, k: np.ndarray, length: np.ndarray) -> np.ndarray:
        """Energy of steps with roughness ``phi`` (m), slope ``k`` and 3-D ``length`` (m)."""
        ...


@dataclass(frozen=True)
class RollingEnergy:
    """E = m g D (C_rr(φ) cos α + sin α) / η, with C_rr(φ) = C_rr0 + gain·φ, tan α = k.

    Downhill steps earn no credit: the energy is clipped at zero, so every step
    costs at least nothing and α₂·D keeps the A* heuristic admissible.
    """

    mass: float
    rolling_resistance: float
    roughness_gain: float
    efficiency: float

    @classmethod
    def of(cls, model: RobotModel) -> RollingEnergy:
        """The model's own mass and ``[power]`` constants."""
        p = model.power
        return cls(model.geometry.mass, p.rolling_resistance, p.roughness_gain, p.efficiency)

    def __call__(self, phi: np.ndarray, k: np.ndarray, length: np.ndarray) -> np.ndarray:
        """Energy of each step; see the class docstring."""
        cos_a = 1.0 / np.sqrt(1.0 + k * k)
        c_rr = self.rolling_resistance + self.roughness_gain * phi
        work = (self.mass * GRAVITY / self.efficiency) * length * cos_a * (c_rr + k)
        return np.maximum(work, 0.0)


def path_energy(
    model: EnergyModel, elevation: np.ndarray, roughness: np.ndarray, resolution: float, cells: Any
) -> float:
    """Energy (J) of driving through grid ``cells`` ((N, 2) rows, cols) in order.

    Each step is priced as the planner prices it (cost (4) without the weights):
    its 3-D length, signed slope and the two cells' mean roughness.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) < 2:
        return 0.0
    a, b = cells[:-1], cells[1:]
    run = np.hypot(*(b - a).T) * resolution
    rise = elevation[b[:, 0], b[:, 1]] - elevation[a[:, 0], a[:, 1]]
    phi = 0.5 * (roughness[a[:, 0], a[:, 1]] + roughness[b[:, 0], b[:, 1]])
    ok = run > 0.0
    k = np.divide(rise, run, out=np.zeros_like(rise), where=ok)
    return float(model(phi[ok], k[ok], np.hypot(rise, run)[ok]).sum())


def flat_energy(model: RollingEnergy, distance: float) -> float:
    """Energy (J) of rolling ``distance`` m on smooth level ground."""
    return float(model(np.float64(0.0), np.float64(0.0), np.float64(max(distance, 0.0))))
