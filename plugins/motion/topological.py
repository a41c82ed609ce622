"""Topological motion model: discrete actions along graph edges (the ``action`` event).

For each move of the event, every particle takes the walkable edge that best matches its
heading + the move (`signloc.localization.actions`): UP/DOWN take a vertical edge. With
probability ``slip`` it takes the next-best edge instead (a neighbouring edge within
``max_turn``). A particle with no edge within ``max_turn`` of the wanted direction
(``max_turn_next`` for the moves after the first, when the heading is already an edge's
direction and only the 8-way quantization of the move separates it from the edge; or no
vertical edge for UP/DOWN) stays and its weight is multiplied by ``stuck_weight``: the
action contradicts that hypothesis. After the moves the heading turns by ``turn`` plus
Gaussian noise of ``heading_noise`` radians. After an UP or DOWN move a share
``vertical_heading_spread`` of the particles gets a uniform heading: a robot leaves
switchback stairs or a lift with doors on two sides facing a way the connector's geometry
does not tell, so the following moves and signs decide.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from signloc import hookimpl
from signloc.directions import ANGLE, PLANAR
from signloc.graph.model import NavGraph
from signloc.localization.actions import ActionGraph
from signloc.particles import Particles
from signloc.plugin_params import Field, PluginParams


class TopologicalMotion:
    """Discrete actions along walkable edges (moves in the 8 directions, UP, DOWN)."""

    events: tuple[str, ...] = ("action",)

    def __init__(self, graph: NavGraph, slip: float = 0.05, max_turn: float = 0.7,
                 stuck_weight: float = 0.05, heading_noise: float = 0.03,
                 move_sigma: float = 0.0, max_turn_next: float = 0.45,
                 vertical_heading_spread: float = 0.5) -> None:
        for name, v in (("slip", slip), ("stuck_weight", stuck_weight),
                        ("vertical_heading_spread", vertical_heading_spread)):
            if not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        if max_turn <= 0 or heading_noise < 0:
            raise ValueError("max_turn must be > 0 and heading_noise >= 0")
        self.graph = graph
        self.actions = ActionGraph(graph)
        self.slip = float(slip)
        self.max_turn = float(max_turn)
        # after the first move the heading is an edge direction: a tighter tolerance
        self.max_turn_next = float(max_turn_next) if max_turn_next > 0 else self.max_turn
        self.stuck_weight = float(stuck_weight)
        self.heading_noise = float(heading_noise)
        self.move_sigma = float(move_sigma)
        self.vertical_heading_spread = float(vertical_heading_spread)

    def _weigh(self, weight: np.ndarray, ok: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """Stuck particles lose weight; with move_sigma, also a soft fit beyond the sector."""
        if self.move_sigma > 0:
            excess = np.maximum(np.where(ok, cost, 0.0) - math.pi / 8, 0.0)
            fit = np.maximum(np.exp(-((excess / self.move_sigma) ** 2)), self.stuck_weight)
            return weight * np.where(ok, fit, self.stuck_weight)
        return np.where(ok, weight, weight * self.stuck_weight)

    def move(self, particles: Particles, event: dict[str, Any], rng: np.random.Generator) -> Particles:
        node = particles.node.astype(np.int64, copy=True)
        heading = particles.heading.astype(float, copy=True)
        weight = particles.weight.astype(float, copy=True)
        n = node.shape[0]
        rows = np.arange(n)
        act = self.actions
        lut = act.planar_lut()
        bins = act.LUT_BINS
        for step, move in enumerate(event.get("moves", [])):
            limit = self.max_turn if step == 0 else self.max_turn_next
            if lut is not None and move in PLANAR:
                # table lookup: best / second-best edge for the wanted direction bin
                wb = np.floor((heading + ANGLE[move]) * (bins / (2 * math.pi))).astype(np.int64) % bins
                k = node * bins + wb
                e1, c1, e2, c2 = lut[0][k], lut[1][k], lut[2][k], lut[3][k]
                ok = c1 <= limit
                if self.slip > 0:
                    slip = (c2 <= limit) & (rng.random(n) < self.slip)
                    edge = np.where(slip, e2, e1)
                else:
                    edge = e1
                edge = np.where(ok, edge, -1)
                c1 = np.where(ok, c1, np.inf)
                ec = np.where(ok, edge, 0)
                node = np.where(ok, act.arrays.walk_dst[ec], node)
                heading = act.heading_after(edge, heading)
                weight = self._weigh(weight, ok, c1)
                continue
            e, cost = act.costs(node, heading, move)
            limit = limit if move in PLANAR else math.inf
            cost = np.where(cost <= limit, cost, np.inf)
            if cost.shape[1] > 1:
                order = np.argsort(cost, axis=1)[:, :2]
                c1 = cost[rows, order[:, 0]]
                c2 = cost[rows, order[:, 1]]
                slip = (rng.random(n) < self.slip) & np.isfinite(c2)
                j = np.where(slip, order[:, 1], order[:, 0])
            else:
                j = np.zeros(n, dtype=np.int64)
                c1 = cost[:, 0]
            ok = np.isfinite(c1)
            edge = np.where(ok, e[rows, j], -1)
            ec = np.where(ok, edge, 0)
            node = np.where(ok, act.arrays.walk_dst[ec], node)
            heading = act.heading_after(edge, heading)
            weight = self._weigh(weight, ok, c1) if move in PLANAR else np.where(
                ok, weight, weight * self.stuck_weight)
            if move not in PLANAR and self.vertical_heading_spread > 0:
                pick = ok & (rng.random(n) < self.vertical_heading_spread)
                heading = np.where(pick, rng.uniform(-math.pi, math.pi, n), heading)
        turn = float(event.get("turn", 0.0))
        noise = rng.normal(0.0, self.heading_noise, n) if self.heading_noise > 0 else 0.0
        heading = (heading + turn + noise + math.pi) % (2 * math.pi) - math.pi
        xyz = None if particles.xyz is None else act.arrays.pos[node].copy()
        return Particles(node, heading, weight, xyz)


class TopologicalParams(PluginParams):
    slip: float = Field(0.05, ge=0, le=1, description="probability of taking the next-best edge")
    max_turn: float = Field(0.7, gt=0, description="radians an edge may be off the wanted "
                            "direction on the first move")
    stuck_weight: float = Field(0.05, ge=0, le=1, description="weight factor of a particle that "
                                "finds no edge for the action")
    heading_noise: float = Field(0.03, ge=0, description="radians of Gaussian heading noise after a move")
    move_sigma: float = Field(0.0, ge=0, description="radians of a soft fit beyond the direction's "
                              "sector (0: hard sector)")
    max_turn_next: float = Field(0.45, description="max_turn for the moves after the first "
                                 "(<= 0: max_turn)")
    vertical_heading_spread: float = Field(0.5, ge=0, le=1, description="share of particles given "
                                           "a uniform heading after UP/DOWN")


@hookimpl
def register_motion_models(register):
    register("topological", TopologicalMotion, params=TopologicalParams)
