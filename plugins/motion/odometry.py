"""Odometry (topometric) motion model: particles carry x, y, z and heading.

For each ``odometry`` event ``delta = [forward, sideways, up, rotation]`` (robot frame at
the start of the increment; the rotation applies after the translation) every particle
samples its own increment, with noise proportional to the increment's size:

* forward/sideways: σ = ``trans_noise`` · |forward, sideways| (+ ``min_trans_noise``),
* up: σ = ``trans_noise`` · |up|,
* rotation: σ = ``rot_noise`` · |rotation| + ``rot_per_m`` · distance (+ ``min_rot_noise``).

Each particle is then attached to the graph: its nearest walkable edge (a KD-tree over
points sampled every ``step`` metres along the edges, heights scaled by ``z_scale`` so
that floors stay apart) and the nearer end node of that edge, which is the node the sign
observation sees. The particle's weight is multiplied by exp(-(d/``graph_sigma``)²),
at least ``offgraph_weight``, where d is its distance from the graph; a particle that left
the graph (always, when ``snap``) is re-drawn onto its nearest edge, near valid nodes.
While moving along an edge the heading is pulled toward the edge's direction by
``heading_snap`` (0 disables) when within ``snap_angle`` of it.

The nearest sample is looked up in a voxel grid (``grid_cell`` metres; a distance
transform of the rasterized samples, built once per graph) when the grid has at most
``grid_max_cells`` cells, else found with the KD-tree.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from signloc import hookimpl
from signloc.graph.model import NavGraph
from signloc.localization.actions import MIN_PLANAR
from signloc.particles import Particles

#: voxel grids per graph (built once per process and graph: ~1 s on the campus graph)
_GRIDS: dict[tuple, tuple[weakref.ref, Any]] = {}


class OdometryMotion:
    """Odometry increments with proportional noise, attached to the nearest walkable edge."""

    events = ("odometry",)

    def __init__(self, graph: NavGraph, trans_noise: float = 0.08, rot_noise: float = 0.08,
                 rot_per_m: float = 0.01, min_trans_noise: float = 0.02,
                 min_rot_noise: float = 0.01, graph_sigma: float = 1.5,
                 offgraph_weight: float = 0.05, snap: bool = True, heading_snap: float = 0.5,
                 snap_angle: float = 0.6, step: float = 0.5, z_scale: float = 5.0,
                 grid_cell: float = 1.0, grid_max_cells: int = 6_000_000) -> None:
        from scipy.spatial import cKDTree

        for name, v in (("trans_noise", trans_noise), ("rot_noise", rot_noise),
                        ("rot_per_m", rot_per_m), ("graph_sigma", graph_sigma), ("step", step),
                        ("z_scale", z_scale)):
            if not float(v) >= 0 or (name in ("graph_sigma", "step", "z_scale") and float(v) <= 0):
                raise ValueError(f"{name} must be positive, got {v}")
        self.graph = graph
        a = graph.arrays()
        self.arrays = a
        self.trans_noise, self.rot_noise, self.rot_per_m = float(trans_noise), float(rot_noise), float(rot_per_m)
        self.min_trans_noise, self.min_rot_noise = float(min_trans_noise), float(min_rot_noise)
        self.graph_sigma, self.offgraph_weight = float(graph_sigma), float(offgraph_weight)
        self.snap, self.heading_snap, self.snap_angle = bool(snap), float(heading_snap), float(snap_angle)
        self.z_scale = float(z_scale)
        # one segment per undirected walkable edge
        src, dst = a.walk_src.astype(np.int64), a.walk_dst.astype(np.int64)
        keep = src < dst
        if not keep.any():
            keep = np.ones_like(src, dtype=bool)
        self.seg_a, self.seg_b = src[keep], dst[keep]
        pa, pb = a.pos[self.seg_a], a.pos[self.seg_b]
        self.seg_pa, self.seg_ab = pa, pb - pa
        self.seg_inv_den = 1.0 / np.maximum((self.seg_ab ** 2).sum(axis=1), 1e-12)
        self.seg_angle = np.arctan2(self.seg_ab[:, 1], self.seg_ab[:, 0])
        self.seg_planar = np.hypot(self.seg_ab[:, 0], self.seg_ab[:, 1]) > MIN_PLANAR
        length = np.linalg.norm(pb - pa, axis=1)
        counts = np.maximum(np.ceil(length / float(step)).astype(np.int64), 1) + 1
        seg = np.repeat(np.arange(self.seg_a.size), counts)
        start = np.repeat(np.cumsum(counts) - counts, counts)
        t = (np.arange(seg.size) - start) / np.repeat(counts - 1, counts)
        pts = pa[seg] + (pb - pa)[seg] * t[:, None]
        self.sample_seg = seg
        self._grid_seg: np.ndarray | None = None
        self.tree = cKDTree(self._scaled(pts))
        key = (id(a), float(step), self.z_scale, float(grid_cell), int(grid_max_cells))
        hit = _GRIDS.get(key)
        if hit is not None and hit[0]() is a:
            self.grid = hit[1]
        else:
            self.grid = self._build_grid(pts, float(grid_cell), int(grid_max_cells))
            _GRIDS[key] = (weakref.ref(a), self.grid)

    def _build_grid(self, pts: np.ndarray, cell: float, max_cells: int):
        """A voxel grid holding each cell's nearest sample point (a distance transform of
        the rasterized samples, heights weighted by z_scale), so that attaching a particle
        is one lookup instead of a KD-tree query. None when disabled or too large."""
        if cell <= 0 or pts.shape[0] == 0:
            return None
        from scipy.ndimage import distance_transform_edt

        size = np.array([cell, cell, cell])
        lo = pts.min(axis=0) - np.array([10.0, 10.0, 2.0])
        hi = pts.max(axis=0) + np.array([10.0, 10.0, 2.0])
        shape = (np.ceil((hi - lo) / size).astype(np.int64) + 1)
        if int(np.prod(shape)) > max_cells:
            return None
        idx = np.floor((pts - lo) / size).astype(np.int64)
        empty = np.ones(tuple(shape), dtype=bool)
        empty[idx[:, 0], idx[:, 1], idx[:, 2]] = False
        owner = np.full(tuple(shape), -1, dtype=np.int64)
        owner[idx[:, 0], idx[:, 1], idx[:, 2]] = np.arange(pts.shape[0])
        ind = distance_transform_edt(empty, sampling=(cell, cell, cell * self.z_scale),
                                     return_distances=False, return_indices=True)
        nearest = owner[ind[0], ind[1], ind[2]].astype(np.int32).reshape(-1)
        return lo, size, shape, nearest

    def nearest_sample(self, xyz: np.ndarray) -> np.ndarray:
        """Index of the nearest sample point (with the grid: to within about two cells)."""
        if self.grid is None:
            return self.tree.query(self._scaled(xyz), k=1)[1]
        lo, size, shape, nearest = self.grid
        i = np.floor((xyz - lo) / size).astype(np.int64)
        np.clip(i, 0, shape - 1, out=i)
        flat = (i[:, 0] * shape[1] + i[:, 1]) * shape[2] + i[:, 2]
        return nearest[flat]

    def nearest_segment(self, xyz: np.ndarray) -> np.ndarray:
        """Index of the walkable segment whose sample point is nearest to each position."""
        if self.grid is None:
            return self.sample_seg[self.nearest_sample(xyz)]
        if self._grid_seg is None:
            self._grid_seg = self.sample_seg[self.grid[3]]  # the grid's owner → its segment
        lo, size, shape, _ = self.grid
        i = ((xyz - lo) / size).astype(np.int64)  # positions lie above lo: truncation = floor
        np.clip(i, 0, shape - 1, out=i)
        return self._grid_seg[(i[:, 0] * shape[1] + i[:, 1]) * shape[2] + i[:, 2]]

    def _scaled(self, xyz: np.ndarray) -> np.ndarray:
        out = np.array(xyz, dtype=float, copy=True)
        out[:, 2] *= self.z_scale
        return out

    def move(self, particles: Particles, event: dict[str, Any], rng: np.random.Generator) -> Particles:
        a = self.arrays
        n = len(particles)
        f, s, u, r = (float(v) for v in event["delta"])
        xyz = a.pos[particles.node].copy() if particles.xyz is None else particles.xyz.astype(float, copy=True)
        heading = particles.heading.astype(float, copy=True)
        weight = particles.weight.astype(float, copy=True)
        dist = math.hypot(f, s)
        st = self.trans_noise * dist + self.min_trans_noise
        sr = self.rot_noise * abs(r) + self.rot_per_m * dist + self.min_rot_noise
        z = rng.standard_normal((4, n), dtype=np.float32)
        fn = f + st * z[0]
        sn = s + st * z[1]
        c, si = np.cos(heading), np.sin(heading)
        xyz[:, 0] += c * fn - si * sn
        xyz[:, 1] += si * fn + c * sn
        xyz[:, 2] += u + (self.trans_noise * abs(u)) * z[2]
        # attach to the graph: exact projection onto the nearest sample's segment
        seg = self.nearest_segment(xyz)
        pa, ab = np.take(self.seg_pa, seg, axis=0), np.take(self.seg_ab, seg, axis=0)
        rel = xyz - pa
        t = np.einsum("ij,ij->i", rel, ab) * self.seg_inv_den.take(seg)
        np.clip(t, 0.0, 1.0, out=t)
        proj = pa + ab * t[:, None]
        diff = xyz - proj
        diff[:, 2] *= self.z_scale
        d2 = np.einsum("ij,ij->i", diff, diff)
        weight *= np.maximum(np.exp(-d2 / (self.graph_sigma ** 2)), self.offgraph_weight)
        if self.snap:
            xyz = proj
        else:
            far = d2 > (3.0 * self.graph_sigma) ** 2
            xyz[far] = proj[far]
        node = np.where(t < 0.5, self.seg_a[seg], self.seg_b[seg])
        if self.heading_snap > 0 and dist > 0.1:
            # the edge direction (either way) nearest to the particle's travel direction
            travel = heading + math.atan2(s, f)
            dd = (self.seg_angle[seg] - travel + math.pi / 2) % math.pi - math.pi / 2
            pull = self.seg_planar[seg] & (np.abs(dd) < self.snap_angle)
            heading = heading + np.where(pull, self.heading_snap * dd, 0.0)
        heading = heading + (r + sr * z[3])
        heading += math.pi
        np.remainder(heading, 2 * math.pi, out=heading)
        heading -= math.pi
        return Particles(node.astype(np.int64), heading, weight, xyz)


@hookimpl
def register_motion_models(register):
    register("odometry", OdometryMotion)
