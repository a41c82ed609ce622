"""Registration of a floor's exterior polygon to its OSM footprint (paper Eq. 1).

Finds the similarity transform M = T + s·R(θ)·F (F = identity, or a mirror about the
x axis when mirroring is allowed) that maximizes IoU(M·P_fp, P_osm). IoU is flat far
from the optimum and has local maxima at the symmetries of a building, so the search
starts from many guesses: the centroids matched, the scale from the areas, and the
rotation from every pairing of the minimum-rotated-rectangle axes and of the principal
axes of both polygons (4 pairings each, × mirror), plus the prior rotation. Each start is
refined with Nelder-Mead over (θ, log s, tx, ty) in normalized units; the best IoU wins,
and among near-ties (symmetric buildings) the rotation closest to the prior wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: IoU differences smaller than this count as ties (resolved by the prior rotation).
TIE_IOU = 0.02


@dataclass(frozen=True)
class Similarity:
    """x' = s·R(θ)·F·x + t, F = diag(1, -1) when `mirror` (a 2D similarity)."""

    theta: float = 0.0
    scale: float = 1.0
    tx: float = 0.0
    ty: float = 0.0
    mirror: bool = False

    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 homogeneous matrix."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        f = -1.0 if self.mirror else 1.0
        return np.array([[self.scale * c, -self.scale * s * f, self.tx],
                         [self.scale * s, self.scale * c * f, self.ty],
                         [0.0, 0.0, 1.0]])

    def apply(self, xy: np.ndarray) -> np.ndarray:
        """Transform points (n, 2) (or (n, 3): z is kept)."""
        pts = np.asarray(xy, dtype=np.float64)
        m = self.matrix
        out = pts.copy()
        out[..., :2] = pts[..., :2] @ m[:2, :2].T + m[:2, 2]
        return out

    def apply_geom(self, geom):
        """Transform a shapely geometry."""
        from shapely import affinity

        m = self.matrix
        return affinity.affine_transform(geom, [m[0, 0], m[0, 1], m[1, 0], m[1, 1], m[0, 2], m[1, 2]])

    def rotate_heading(self, angle: float) -> float:
        """The world direction of a local direction `angle` (radians)."""
        a = -angle if self.mirror else angle
        return a + self.theta

    def compose(self, first: Similarity) -> Similarity:
        """self ∘ first (apply `first`, then self)."""
        m = self.matrix @ first.matrix
        return Similarity.from_matrix(m)

    @staticmethod
    def from_matrix(m: np.ndarray) -> Similarity:
        a, b, c, d = m[0, 0], m[0, 1], m[1, 0], m[1, 1]
        det = a * d - b * c
        mirror = det < 0
        scale = math.sqrt(abs(det))
        theta = math.atan2(c, a)
        return Similarity(theta, scale, float(m[0, 2]), float(m[1, 2]), bool(mirror))

    def as_dict(self) -> dict[str, Any]:
        return {"rotation_deg": math.degrees(self.theta), "scale": self.scale,
                "translation": [self.tx, self.ty], "mirror": self.mirror}


@dataclass
class Registration:
    """The result: the transform, its IoU and how the search went."""

    transform: Similarity
    iou: float
    starts: int = 0
    evaluations: int = 0
    candidates: list[tuple[float, Similarity]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"iou": round(self.iou, 4), **self.transform.as_dict(), "starts": self.starts,
                "evaluations": self.evaluations}


def iou(a, b) -> float:
    """Intersection over union of two shapely areas (0 when either is empty)."""
    if a.is_empty or b.is_empty:
        return 0.0
    inter = a.intersection(b).area
    union = a.area + b.area - inter
    return float(inter / union) if union > 0 else 0.0


def _clean(poly):
    import shapely

    if poly is None or poly.is_empty:
        raise ValueError("empty polygon")
    if poly.geom_type not in ("Polygon", "MultiPolygon", "GeometryCollection"):
        raise ValueError(f"expected a polygon, got {poly.geom_type}")
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    poly = shapely.get_parts(poly)
    polys = [p for p in poly if p.geom_type in ("Polygon", "MultiPolygon") and p.area > 0]
    if not polys:
        raise ValueError("polygon has no area")
    return shapely.union_all(polys)


def _simplified(poly, rel: float = 0.003, max_vertices: int = 200):
    """`poly` simplified to `rel`·sqrt(area), coarser until it has ≤ `max_vertices`."""
    import shapely

    parts = [p for p in shapely.get_parts(poly) if p.area >= 0.005 * poly.area]
    poly = shapely.union_all(parts) if parts else poly
    tol = rel * math.sqrt(poly.area)
    out = poly
    for _ in range(6):
        cand = poly.simplify(tol, preserve_topology=True)
        if cand.is_empty or cand.area <= 0:
            break
        out = cand
        if shapely.get_num_coordinates(out) <= max_vertices:
            break
        tol *= 2
    return out


def _axis_angles(poly) -> list[float]:
    """Orientations (mod π) of the long axis: minimum rotated rectangle, principal axes."""
    out = []
    mrr = poly.minimum_rotated_rectangle
    if mrr.geom_type == "Polygon":
        c = np.asarray(mrr.exterior.coords)[:3]
        e1, e2 = c[1] - c[0], c[2] - c[1]
        e = e1 if np.hypot(*e1) >= np.hypot(*e2) else e2
        out.append(math.atan2(e[1], e[0]))
    # principal axes of the area: second moments of a uniform grid sample (robust to
    # vertex density); the boundary vertices when the grid misses a thin polygon
    import shapely

    minx, miny, maxx, maxy = poly.bounds
    n = 40
    gx, gy = np.meshgrid(np.linspace(minx, maxx, n), np.linspace(miny, maxy, n))
    inside = shapely.contains_xy(poly, gx.ravel(), gy.ravel())
    if inside.sum() >= 3:
        q = np.stack([gx.ravel()[inside], gy.ravel()[inside]], 1)
    else:
        q = np.concatenate([np.asarray(p.exterior.coords) for p in shapely.get_parts(poly)])
        if len(q) < 3:
            return out
    q = q - q.mean(0)
    _, v = np.linalg.eigh(q.T @ q)
    out.append(math.atan2(v[1, 1], v[0, 1]))
    return out


def register_polygons(
    floor_poly,
    osm_poly,
    *,
    allow_mirror: bool = False,
    allow_scale: bool = True,
    prior_rotation: float | None = 0.0,
    prior_scale: float | None = None,
    extra_starts: int = 4,
    seed: int = 0,
    max_evals: int = 400,
    refine_top: int = 8,
    scale_bounds: tuple[float, float] | None = None,
) -> Registration:
    """Similarity transform taking `floor_poly` (local metres) onto `osm_poly` (world).

    `prior_rotation` (radians; None = no prior) is the expected rotation, used as an extra
    start and to break near-ties between symmetric solutions. `allow_scale=False` fixes
    the scale at `prior_scale` (or 1); `scale_bounds` (lo, hi) keeps it in a range (a
    plan with a known scale that may cover only part of the footprint). Polygons are
    shapely geometries. Stages: normalize (`_IouProblem`), rotation starts from the
    polygons' axes (`_starts`), Nelder-Mead refinement of the best starts (`_refine`),
    the prior breaking near-ties (`_choose`).
    """
    P_full, Q_full = _clean(floor_poly), _clean(osm_poly)
    # IoU hardly changes under a fine simplification, the cost of each evaluation does
    prob = _IouProblem.build(_simplified(P_full), _simplified(Q_full), allow_scale,
                             prior_scale, scale_bounds)
    starts = _starts(prob, allow_mirror, prior_rotation, extra_starts, seed)
    results = sorted(((prob.cost(x0, m), x0, m) for x0, m in
                      ((np.array([th, math.log(prob.s0), 0.0, 0.0]), m) for th, m in starts)),
                     key=lambda r: r[0])
    refined = _refine(prob, results[:refine_top], max_evals)
    chosen = _choose(refined, prior_rotation)
    T = prob.to_world(chosen[1], chosen[2])
    cands = [(1.0 - c, prob.to_world(x, m)) for c, x, m in refined[:6]]
    return Registration(T, iou(T.apply_geom(P_full), Q_full), starts=len(starts),
                        evaluations=prob.evals, candidates=cands)


@dataclass
class _IouProblem:
    """1 - IoU of the moved floor polygon and the footprint, in a normalized frame:
    both centred, unit length = sqrt(area of the footprint). x = (theta, log s, tx, ty)."""

    Pn: Any
    Qn: Any
    cp: Any
    cq: Any
    L: float
    s0: float
    allow_scale: bool
    log_lo: float
    log_hi: float
    ap: list[float]
    aq: list[float]
    evals: int = 0

    @classmethod
    def build(cls, P, Q, allow_scale: bool, prior_scale: float | None,
              scale_bounds: tuple[float, float] | None) -> _IouProblem:
        from shapely import affinity

        cp, cq = P.centroid, Q.centroid
        L = math.sqrt(Q.area)
        Pn = affinity.affine_transform(P, [1, 0, 0, 1, -cp.x, -cp.y])
        Qn = affinity.affine_transform(Q, [1 / L, 0, 0, 1 / L, -cq.x / L, -cq.y / L])
        s_area = math.sqrt(Q.area / P.area)
        s0 = (prior_scale if prior_scale else s_area) if allow_scale else (prior_scale or 1.0)
        if allow_scale and scale_bounds:
            s0 = min(max(s0, scale_bounds[0]), scale_bounds[1])
        lo, hi = (math.log(scale_bounds[0]), math.log(scale_bounds[1])) if scale_bounds \
            else (-math.inf, math.inf)
        return cls(Pn, Qn, cp, cq, L, s0, allow_scale, lo, hi, _axis_angles(P), _axis_angles(Q))

    def make(self, x: np.ndarray, mirror: bool) -> Similarity:
        theta, logs, tx, ty = x
        s = math.exp(logs) if self.allow_scale else self.s0
        return Similarity(theta, s / self.L, tx, ty, mirror)  # in the normalized frame

    def cost(self, x: np.ndarray, mirror: bool) -> float:
        self.evals += 1
        if self.allow_scale and not self.log_lo <= x[1] <= self.log_hi:  # outside the allowed scales
            return 1.0 + min(abs(x[1] - self.log_lo), abs(x[1] - self.log_hi))
        return 1.0 - iou(self.make(x, mirror).apply_geom(self.Pn), self.Qn)

    def to_world(self, x: np.ndarray, mirror: bool) -> Similarity:
        """Back to world units: x_world = L * (M_n (x - cp)) + cq."""
        norm_in = Similarity(0.0, 1.0, -self.cp.x, -self.cp.y)
        out = Similarity(0.0, self.L, self.cq.x, self.cq.y)
        return out.compose(self.make(x, mirror).compose(norm_in))


def _starts(prob: _IouProblem, allow_mirror: bool, prior_rotation: float | None,
            extra_starts: int, seed: int) -> list[tuple[float, bool]]:
    """Start rotations: axis pairs of the two polygons (x 4 quarter turns), the prior and
    random ones, per mirroring; starts closer than 3 degrees merged."""
    rng = np.random.default_rng(seed)
    starts: list[tuple[float, bool]] = []
    for mirror in ([False, True] if allow_mirror else [False]):
        sgn = -1.0 if mirror else 1.0
        for a in prob.ap:
            for b in prob.aq:
                for k in range(4):
                    starts.append((b - sgn * a + k * math.pi / 2, mirror))
        if prior_rotation is not None:
            starts.append((prior_rotation, mirror))
        for _ in range(extra_starts):
            starts.append((float(rng.uniform(-math.pi, math.pi)), mirror))
    uniq: list[tuple[float, bool]] = []
    for th, m in starts:
        th = math.atan2(math.sin(th), math.cos(th))
        if not any(m == m2 and abs(math.atan2(math.sin(th - t2), math.cos(th - t2))) < math.radians(3)
                   for t2, m2 in uniq):
            uniq.append((th, m))
    return uniq


def _refine(prob: _IouProblem, starts: list[tuple[float, np.ndarray, bool]],
            max_evals: int) -> list[tuple[float, np.ndarray, bool]]:
    """Nelder-Mead from each start (and a smaller restart); (cost, x, mirror), best first."""
    from scipy.optimize import minimize

    refined: list[tuple[float, np.ndarray, bool]] = []
    for _c0, x0, mirror in starts:
        simplex = np.array([x0, x0 + [0.15, 0, 0, 0], x0 + [0, 0.1, 0, 0],
                            x0 + [0, 0, 0.08, 0], x0 + [0, 0, 0, 0.08]])
        if not prob.allow_scale:
            simplex[2, 1] = x0[1]
            simplex[2, 2] += 0.04
        res = minimize(prob.cost, x0, args=(mirror,), method="Nelder-Mead",
                       options={"initial_simplex": simplex, "maxfev": max_evals,
                                "xatol": 1e-4, "fatol": 1e-5})
        # a second, smaller restart escapes a collapsed simplex
        res2 = minimize(prob.cost, res.x, args=(mirror,), method="Nelder-Mead",
                        options={"maxfev": max_evals // 2, "xatol": 1e-5, "fatol": 1e-6})
        best = res2 if res2.fun <= res.fun else res
        refined.append((float(best.fun), best.x, mirror))
    refined.sort(key=lambda r: r[0])
    return refined


def _choose(refined: list[tuple[float, np.ndarray, bool]],
            prior_rotation: float | None) -> tuple[float, np.ndarray, bool]:
    """The best solution; among near-ties (symmetric shapes) the one nearest the prior."""
    ties = [r for r in refined if r[0] <= refined[0][0] + TIE_IOU]
    if prior_rotation is None or len(ties) < 2:
        return refined[0]

    def dist(r):
        d = r[1][0] - prior_rotation
        return abs(math.atan2(math.sin(d), math.cos(d))) + (0.5 if r[2] else 0.0)

    return min(ties, key=dist)
