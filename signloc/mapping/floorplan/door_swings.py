"""Doors from their swing symbol: a leaf drawn from the hinge and a quarter-circle arc
from the leaf's tip to the far jamb (the commonest door symbol of architectural plans).

The symbol gives a door's position even where the wall shows no gap (thin CAD walls, a
gap closed by downscaling). Candidates come from the leaves: straight axis-aligned runs of
ink as long as a door is wide (`radius_m`); each end of a run is tried as the leaf's tip,
and the arc from it around the hinge to either side is scored on the ink. A swing is kept
when its arc is drawn, the quarter disc it sweeps is clear, the circle does not go on past
the tip or the jamb (a round table, a stair turn or a curved wall does) and a wall runs on
behind the hinge. Two swings whose jambs meet are one double door. Coordinates are
working pixels: x = column, y = row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


@dataclass
class DoorSwing:
    """One door found from its swing (working pixels, x/y)."""

    a: tuple[float, float]  # one end of the opening (a hinge)
    b: tuple[float, float]  # the other end (the far jamb, or the other leaf's hinge)
    side: tuple[float, float]  # unit vector from the wall into the space the door swings into
    radius_px: float  # leaf length (for a double door: the longer one)
    double: bool = False

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.a[0] + self.b[0]), 0.5 * (self.a[1] + self.b[1]))

    @property
    def width_px(self) -> float:
        return float(np.hypot(self.b[0] - self.a[0], self.b[1] - self.a[1]))


Share = Annotated[float, Field(strict=True, ge=0.0, le=1.0)]


class SwingRules(BaseModel):
    """What a swing must show (shares of samples on ink, dilated by a pixel). Validated
    like `FloorplanParams` (a share outside [0, 1] or an unknown rule is refused); not a
    plan parameter: the defaults are the detector's, measured on real plans."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    arc_min: Share = 0.8  # of the arc (10°–80° of the quarter)
    clear_max: Share = 0.12  # of the swept quarter disc's inside
    ring_max: Share = 0.3  # of a ring just outside the arc
    beyond_max: Share = 0.45  # of the circle's continuation past the tip and the jamb
    beyond_one_max: Share = 0.85  # of the one past the tip or the one past the jamb
    wall_min: Share = 0.7  # of the wall line behind the hinge or past the jamb
    wall_m: Annotated[float, Field(strict=True, gt=0.0, le=2.0)] = 0.5  # that line's length (m)


def _runs(mask: np.ndarray, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertical runs of `mask` with length in [lo, hi]: (column, first row, last row)."""
    m = np.zeros((mask.shape[0] + 2, mask.shape[1]), np.int8)
    m[1:-1] = mask
    d = np.diff(m, axis=0)
    sr, sc = np.nonzero(d.T == 1)  # transposed: sorted by column, then row
    er, ec = np.nonzero(d.T == -1)
    length = ec - sc
    keep = (length >= lo) & (length <= hi)
    return sr[keep], sc[keep], ec[keep] - 1


def _candidates(ink: np.ndarray, r_lo: int, r_hi: int, extra: int) -> np.ndarray:
    """Leaf tips with their direction to the hinge and the run's length: rows of
    (tip x, tip y, dx, dy, length)."""
    out = []
    for transpose in (False, True):
        m = ink.T if transpose else ink
        col, top, bot = _runs(m, r_lo - 1, r_hi + extra)
        for tip, d in ((top, 1), (bot, -1)):
            xy = np.c_[col, tip] if not transpose else np.c_[tip, col]
            dd = np.array([0, d] if not transpose else [d, 0])
            out.append(np.c_[xy, np.broadcast_to(dd, xy.shape), bot - top + 1])
    return np.concatenate(out).astype(np.float64)


def _share(inkd: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Share of sample points on ink: pts (..., n, 2) x/y → (...)."""
    h, w = inkd.shape
    x = np.rint(pts[..., 0]).astype(np.int64)
    y = np.rint(pts[..., 1]).astype(np.int64)
    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    v = inkd[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)] & ok
    return v.mean(axis=-1)


def _arc(h: np.ndarray, r: np.ndarray, d: np.ndarray, s: np.ndarray, deg: np.ndarray,
         frac: float = 1.0) -> np.ndarray:
    """Points H + frac·r·(−d cos θ + s sin θ) for θ in `deg`: (n, len(deg), 2)."""
    t = np.radians(deg)[None, :, None]
    rr = (frac * r)[:, None, None]
    return h[:, None, :] + rr * (-d[:, None, :] * np.cos(t) + s[:, None, :] * np.sin(t))


def find_door_swings(ink: np.ndarray, px_per_m: float, radius_m: tuple[float, float] = (0.6, 1.2),
                     wall_max_m: float = 0.6, rules: SwingRules | None = None) -> list[DoorSwing]:
    """The door swings drawn in `ink` (bool, working pixels at `px_per_m`), with leaves
    `radius_m` long, in the plan's axes; double doors as one. See the module docstring."""
    import cv2

    rules = rules or SwingRules()
    r_lo = max(4, int(np.floor(radius_m[0] * px_per_m)))
    r_hi = max(r_lo, int(np.ceil(radius_m[1] * px_per_m)))
    inkd = cv2.dilate(ink.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    # a leaf run may go on through the wall at its hinge
    cand = _candidates(ink, r_lo, r_hi, int(np.ceil(wall_max_m * px_per_m)))
    if len(cand) == 0:
        return []
    found = []
    for r in range(r_lo, r_hi + 1):
        # the run is the leaf, from its tip to the hinge (a drawn leaf may stop a little
        # short of the arc's radius; the run may go on through the wall)
        sel = cand[cand[:, 4] >= 0.85 * r]
        tip, d = sel[:, :2], sel[:, 2:4]
        for sign in (1.0, -1.0):
            s = sign * d[:, ::-1]  # across the leaf: the jamb's side
            keep = _swing_ok(ink, inkd, tip, d, s, float(r), px_per_m, rules)
            for i in np.flatnonzero(keep):
                h = tip[i] + r * d[i]
                found.append((h, h + r * s[i], tip[i], float(r), float(keep[i])))
    return _pair_doubles(_best_per_place(found), px_per_m)


def _wall_share(inkd: np.ndarray, h: np.ndarray, s: np.ndarray, d: np.ndarray,
                length_px: float, offsets: tuple[float, ...] = (-4.0, -2.0, 0.0, 2.0, 4.0)
                ) -> np.ndarray:
    """Share of ink on the line from `h` away from the opening (−`s`), `length_px` long,
    at the best of `offsets` across it (a hinge sits on a wall face, not its middle)."""
    back = np.linspace(2.0, max(3.0, length_px), 8)
    best = np.zeros(len(h))
    for off in offsets:
        line = h[:, None, :] - s[:, None, :] * back[None, :, None] + d[:, None, :] * off
        best = np.maximum(best, _share(inkd, line))
    return best


def _inner(h: np.ndarray, d: np.ndarray, s: np.ndarray, r: float, margin_px: float = 4.5
           ) -> np.ndarray:
    """Sample points inside the swept quarter disc, `margin_px` or more from the leaf and
    the wall line (a thick leaf or wall, dilated, reaches that far) and inside the arc:
    (n, k, 2)."""
    f, deg = np.meshgrid(np.arange(0.3, 0.81, 0.1), np.arange(15.0, 76.0, 7.5))
    f, t = f.ravel(), np.radians(deg.ravel())
    ok = (np.minimum(np.sin(t), np.cos(t)) * f * r >= margin_px) & (f * r <= r - 3.0)
    if not ok.any():
        ok = (deg.ravel() == 45.0) & (f == f.max())
    f, t = f[ok], t[ok]
    off = r * f[None, :, None] * (-d[:, None, :] * np.cos(t)[None, :, None]
                                  + s[:, None, :] * np.sin(t)[None, :, None])
    return h[:, None, :] + off


def _swing_ok(ink: np.ndarray, inkd: np.ndarray, tip: np.ndarray, d: np.ndarray,
              s: np.ndarray, r: float, px_per_m: float, rules: SwingRules) -> np.ndarray:
    """Which candidates (a leaf's tip, direction d to the hinge, jamb side s) at radius `r` are
    swings (on `inkd`, the ink dilated by a pixel): their score where they are (how well
    the arc and the wall are drawn, and the arc on the exact `ink`: the best radius and
    hinge of the several the tolerance lets through), 0 elsewhere. The tests run in turn,
    each on the candidates the ones before left."""
    score = np.zeros(len(tip))
    h = tip + r * d
    step = max(3.0, 90.0 / max(4.0, r))  # about a pixel apart along the arc
    arc_deg = np.arange(10.0, 80.01, step)

    def arc_share(i: np.ndarray, deg: np.ndarray, frac: float = 1.0, m: np.ndarray = inkd):
        return _share(m, _arc(h[i], np.full(len(i), r), d[i], s[i], deg, frac))

    idx = np.flatnonzero(arc_share(np.arange(len(tip)), arc_deg) >= rules.arc_min)
    idx = idx[_share(inkd, _inner(h[idx], d[idx], s[idx], r)) <= rules.clear_max]
    # a drawn arc is a thin stroke: the ring just outside it is clear too (a box of
    # furniture lines near the wall is no arc); its middle only: a jamb wall may run by
    # its end
    idx = idx[arc_share(idx, np.arange(25.0, 66.0, 5.0), 1.0 + max(3.5, 0.2 * r) / r)
              <= rules.ring_max]
    # a leaf opened flat against a wall has that wall past its tip: one side may be
    # partly inked, a circle (a table) or a long curve (a curved wall) inks it all
    past_tip = arc_share(idx, np.arange(-45.0, -19.9, step))
    past_jamb = arc_share(idx, np.arange(125.0, 150.1, step))
    idx = idx[(np.maximum(past_tip, past_jamb) <= rules.beyond_one_max)
              & (0.5 * (past_tip + past_jamb) <= rules.beyond_max)]
    # the wall the door sits in goes on behind the hinge or past the jamb (one of the two:
    # a hinge by a wall corner, a double door's middle): a leaf read as the wall does not
    wall = np.maximum(_wall_share(inkd, h[idx], s[idx], d[idx], rules.wall_m * px_per_m),
                      _wall_share(inkd, h[idx] + r * s[idx], -s[idx], d[idx],
                                  rules.wall_m * px_per_m))
    idx, wall = idx[wall >= rules.wall_min], wall[wall >= rules.wall_min]
    score[idx] = arc_share(idx, arc_deg) + wall + arc_share(idx, arc_deg, m=ink)
    return score


def _best_per_place(found: list, min_sep: float = 0.5) -> list:
    """One swing per arc, the best-scored: of those with hinges and jambs within `min_sep`
    of a radius (one arc read at several radii, a thick arc), and of an arc read both ways
    round (its leaf taken for the wall: tip and jamb swapped), and of openings whose
    centres are within 0.7 of the larger radius. Where several read the same arc the same
    way equally well (a thick arc), their mean geometry: the middle of the stroke."""
    found.sort(key=lambda f: -f[4])
    kept: list = []
    ties: list[list] = []
    cell = 2.0 * max((f[3] for f in found), default=1.0)  # hinges of one arc: a cell apart
    grid: dict[tuple[int, int], list[int]] = {}
    for f in found:
        h, j, tip, r, score = f
        sep = min_sep * r
        gx, gy = int(h[0] // cell), int(h[1] // cell)
        near = [i for dx in (-1, 0, 1) for dy in (-1, 0, 1) for i in grid.get((gx + dx, gy + dy), ())]
        for i in near:
            k, g = kept[i], ties[i]
            if (np.hypot(*(h - k[0])) < sep and (
                    np.hypot(*(j - k[1])) < sep or (np.hypot(*(j - k[2])) < sep
                                                     and np.hypot(*(tip - k[1])) < sep))
                    or np.hypot(*(0.5 * (h + j) - 0.5 * (k[0] + k[1]))) < 0.7 * max(r, k[3])):
                if score >= k[4] - 1e-9 and _same_way(f, k):
                    g.append(f)
                break
        else:
            grid.setdefault((gx, gy), []).append(len(kept))
            kept.append(f)
            ties.append([f])
    return [tuple(np.mean([g[i] for g in group], axis=0) for i in range(4)) + (group[0][4],)
            for group in ties]


def _same_way(f: tuple, k: tuple) -> bool:
    """Two readings of a swing with the same side and the same jamb direction."""
    return bool(np.dot(f[2] - f[0], k[2] - k[0]) > 0.9 * f[3] * k[3]
                and np.dot(f[1] - f[0], k[1] - k[0]) > 0.9 * f[3] * k[3])


def _pair_doubles(kept: list, px_per_m: float, tol_m: float = 0.25) -> list[DoorSwing]:
    """Two swings into the same side whose jambs meet, hinges apart along one line: a
    double door, its opening from hinge to hinge."""
    used = [False] * len(kept)
    out: list[DoorSwing] = []
    sides = [(f[2] - f[0]) / f[3] for f in kept]
    for i, (h, j, _, r, _) in enumerate(kept):
        side = sides[i]
        if used[i]:
            continue
        for k in range(i + 1, len(kept)):
            h2, j2, _, r2, _ = kept[k]
            side2 = sides[k]
            if (not used[k] and np.hypot(*(j - j2)) <= tol_m * px_per_m
                    and float(np.dot(side, side2)) > 0.9):
                used[i] = used[k] = True
                out.append(DoorSwing(_xy(h), _xy(h2), _xy(side), float(max(r, r2)), double=True))
                break
        if not used[i]:
            used[i] = True
            out.append(DoorSwing(_xy(h), _xy(j), _xy(side), float(r)))
    return out


def _xy(v: np.ndarray) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def spaces_of(labels: np.ndarray, sw: DoorSwing, reach_px: float) -> tuple[int, int]:
    """The area labels on the two sides of a swing's opening: (the side it swings into,
    the other), each the first labelled pixel met walking from the opening's centre
    across the wall, up to `reach_px` (0: none within reach)."""
    c, n = np.asarray(sw.centre), np.asarray(sw.side)
    t = np.arange(0.0, reach_px + 1.0, 1.0)
    out = []
    for sign in (1.0, -1.0):
        pts = c[None, :] + sign * t[:, None] * n[None, :]
        x = np.clip(np.rint(pts[:, 0]).astype(int), 0, labels.shape[1] - 1)
        y = np.clip(np.rint(pts[:, 1]).astype(int), 0, labels.shape[0] - 1)
        hit = labels[y, x]
        hit = hit[hit > 0]
        out.append(int(hit[0]) if len(hit) else 0)
    return out[0], out[1]


def chord_pixels(sw: DoorSwing) -> tuple[np.ndarray, np.ndarray]:
    """The pixels (rows, cols) of the opening, hinge to jamb."""
    n = max(2, int(np.ceil(sw.width_px)) + 1)
    t = np.linspace(0.0, 1.0, n)
    x = np.rint(sw.a[0] + t * (sw.b[0] - sw.a[0])).astype(int)
    y = np.rint(sw.a[1] + t * (sw.b[1] - sw.a[1])).astype(int)
    return y, x


def seal_mask(shape: tuple[int, ...], swings: list[DoorSwing], extend_px: float = 1.5
              ) -> np.ndarray:
    """The openings of `swings` drawn as lines (2 px wide, `extend_px` longer at each end
    to meet the jambs): a barrier that parts the spaces a door joins, as a closed door
    would (an open swing leaves the opening to the sealing radius, which wide rooms and
    corridors leak through)."""
    import cv2

    m = np.zeros(shape[:2], np.uint8)
    for sw in swings:
        a, b = np.asarray(sw.a), np.asarray(sw.b)
        u = (b - a) / max(sw.width_px, 1e-9)
        p, q = np.rint(a - extend_px * u).astype(int), np.rint(b + extend_px * u).astype(int)
        cv2.line(m, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), 1, 2)
    return m.astype(bool)


def swept_mask(shape: tuple[int, ...], sw: DoorSwing, grow_px: float = 1.5) -> np.ndarray:
    """The quarter disc(s) a door's leaf sweeps (a double door's two), `grow_px` larger
    (its arc's stroke): part of the space it swings into."""
    import cv2

    m = np.zeros(shape[:2], np.uint8)
    a, b = np.asarray(sw.a), np.asarray(sw.b)
    r = sw.width_px / 2.0 if sw.double else sw.width_px
    hinges = ((a, b), (b, a)) if sw.double else ((a, b),)
    side = np.degrees(np.arctan2(sw.side[1], sw.side[0]))
    for h, other in hinges:
        jamb = np.degrees(np.arctan2(*(other - h)[::-1]))
        lo, hi = sorted((side, jamb))
        if hi - lo > 180:
            lo, hi = hi, lo + 360
        cv2.ellipse(m, (int(round(h[0])), int(round(h[1]))), (int(round(r + grow_px)),) * 2,
                    0, lo, hi, 1, -1)
    return m.astype(bool)
