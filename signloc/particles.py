"""The particle set: structure of arrays over (graph node, heading), optionally x, y, z."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Particles:
    """N particles. ``node`` holds graph array indices (`NavGraph.arrays().index`),
    ``heading`` radians in [-pi, pi), ``weight`` normalized weights; ``xyz`` (N×3) is set
    in topometric mode (odometry motion) and None otherwise.

    Topometric particles also carry their place on the walkable graph
    (`signloc.localization.topometric`): ``edge`` (a walkable CSR edge index), ``frac``
    (the fraction travelled along it) and ``resid`` (N×4: sideways drift and
    unexplained motion on the current edge and distance walked since the last turn, in
    metres, and the rotation since the last translation; kept by the odometry model)."""

    node: np.ndarray
    heading: np.ndarray
    weight: np.ndarray
    xyz: np.ndarray | None = None
    edge: np.ndarray | None = None
    frac: np.ndarray | None = None
    resid: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.node.shape[0])

    def copy(self) -> Particles:
        return self.take(slice(None))

    def take(self, idx: np.ndarray | slice) -> Particles:
        """The particles at `idx` (indices or a slice), every array copied."""
        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else np.array(a[idx], copy=True)

        def need(a: np.ndarray) -> np.ndarray:
            return np.array(a[idx], copy=True)

        return Particles(need(self.node), need(self.heading), need(self.weight), pick(self.xyz),
                         pick(self.edge), pick(self.frac), pick(self.resid))
