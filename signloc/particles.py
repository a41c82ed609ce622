"""The particle set: structure of arrays over (graph node, heading), optionally x, y, z."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Particles:
    """N particles. ``node`` holds graph array indices (`NavGraph.arrays().index`),
    ``heading`` radians in [-pi, pi), ``weight`` normalized weights; ``xyz`` (N×3) is set
    in topometric mode (odometry motion) and None otherwise."""

    node: np.ndarray
    heading: np.ndarray
    weight: np.ndarray
    xyz: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.node.shape[0])

    def copy(self) -> Particles:
        return Particles(self.node.copy(), self.heading.copy(), self.weight.copy(),
                         None if self.xyz is None else self.xyz.copy())
