"""The simulated range sensor: which of the world's hidden obstacle cells a robot sees now.

Local replanning (paper §IV) needs the prior map's errors to be found while
driving. A :class:`RangeSensor` holds the cells of the true world that the
robot's prior map lacks and reveals those within the sensor's range and field
of view of the true pose; each cell is reported once.
"""

from __future__ import annotations

import numpy as np

from cams.config.robot_model import Sensor
from cams.world.site import SiteMaps


class RangeSensor:
    """Reveals hidden obstacle cells within range and field of view, each once.

    Args:
        sensor: the robot description's ``[sensor]`` table (range, fov_deg).
        prior: the robot's prior maps; truth: the true world's maps. The cells
            to find are ``truth.hidden`` that the prior map does not forbid.
    """

    def __init__(self, sensor: Sensor, prior: SiteMaps, truth: SiteMaps):
        """Collect the unknown cells and their world positions."""
        self.range = float(sensor.range)
        self.half_fov = float(np.radians(sensor.fov_deg)) / 2.0
        self.cells = np.argwhere(truth.hidden & ~prior.forbidden)
        xs, ys = truth.terrain.cell_to_world(self.cells[:, 0], self.cells[:, 1])
        self.xy = np.column_stack([xs, ys]).reshape(-1, 2)
        self._last: tuple[float, float, float] | None = None  # the pose of the last look

    def forget(self, cells: np.ndarray) -> None:
        """Stop looking for ``cells`` (M, 2), e.g. obstacles a teammate already shared."""
        if not len(self.cells) or not len(cells):
            return
        width = max(int(self.cells[:, 1].max()), int(np.max(cells[:, 1]))) + 1
        known = np.isin(
            self.cells[:, 0] * width + self.cells[:, 1],
            np.asarray(cells)[:, 0] * width + np.asarray(cells)[:, 1],
        )
        self.cells, self.xy = self.cells[~known], self.xy[~known]

    def sense(self, pose: tuple[float, float, float]) -> np.ndarray:
        """Cells (M, 2) seen for the first time from the true ``pose`` (x, y, θ)."""
        if not len(self.cells) or pose == self._last:  # standing still: nothing new to see
            return self.cells[:0]
        self._last = pose
        x, y, th = pose
        dx, dy = self.xy[:, 0] - x, self.xy[:, 1] - y
        near = np.flatnonzero((np.abs(dx) <= self.range) & (np.abs(dy) <= self.range))
        dx, dy = dx[near], dy[near]
        bearing = np.abs((np.arctan2(dy, dx) - th + np.pi) % (2 * np.pi) - np.pi)
        seen = np.zeros(len(self.cells), bool)
        seen[near] = (np.hypot(dx, dy) <= self.range) & (bearing <= self.half_fov + 1e-12)
        out = self.cells[seen]
        if len(out):  # most looks find nothing: then the arrays need no copy
            self.cells, self.xy = self.cells[~seen], self.xy[~seen]
        return out
