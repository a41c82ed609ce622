"""Registration of floor exteriors to OSM footprints (paper Eq. 1) on real footprints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from mapping_helpers import NU_OSM, nu_graph
from shapely import wkt

from signloc.mapping.registration import Similarity, iou, register_polygons

pytestmark = pytest.mark.skipif(not NU_OSM.exists(), reason="shared OSM data not present")


def _noisy(poly, rng, rel: float):
    """Jitter every exterior vertex by N(0, rel·sqrt(area)) (a sloppy tracing)."""
    sd = rel * math.sqrt(poly.area)
    c = np.asarray(poly.exterior.coords)
    c = c + rng.normal(0.0, sd, c.shape)
    c[-1] = c[0]
    return shapely.make_valid(shapely.Polygon(c))


def _random_similarity(rng, mirror=False) -> Similarity:
    return Similarity(float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(0.05, 4.0)),
                      float(rng.uniform(-5e4, 5e4)), float(rng.uniform(-5e4, 5e4)), mirror)


def _footprints(n: int, seed: int = 3):
    g = nu_graph()
    polys = [wkt.loads(g.node(b)["polygon"]) for b in sorted(g.nodes("building"))
             if g.node(b).get("area", 0) > 300]
    polys = [p for p in polys if p.geom_type == "Polygon"]
    rng = np.random.default_rng(seed)
    return [polys[i] for i in rng.choice(len(polys), n, replace=False)]


def test_similarity_algebra():
    rng = np.random.default_rng(0)
    a, b = _random_similarity(rng), _random_similarity(rng, mirror=True)
    pts = rng.normal(size=(20, 2))
    ab = a.compose(b)
    assert np.allclose(ab.apply(pts), a.apply(b.apply(pts)))
    back = Similarity.from_matrix(ab.matrix)
    assert back.mirror and np.allclose(back.matrix, ab.matrix)
    p3 = np.c_[pts, np.full(20, 7.0)]
    assert np.allclose(a.apply(p3)[:, 2], 7.0)  # z untouched
    poly = shapely.Polygon(pts[:3])
    assert np.allclose(np.asarray(a.apply_geom(poly).exterior.coords)[:3], a.apply(pts[:3]))


@pytest.mark.slow
def test_osm_footprints_recovered_under_random_similarity_and_noise():
    rng = np.random.default_rng(11)
    ious = []
    for Q in _footprints(12):
        T = _random_similarity(rng)
        P_clean = T.apply_geom(Q)  # the floor plan's exterior, in its own frame
        P = _noisy(P_clean, rng, 0.005)
        r = register_polygons(P, Q, prior_rotation=None)
        assert r.iou >= 0.9
        ious.append(iou(r.transform.apply_geom(P_clean), Q))  # against the true shape
    assert min(ious) >= 0.95, ious
    assert float(np.median(ious)) >= 0.97


@pytest.mark.slow
def test_mirrored_plans_need_mirroring():
    rng = np.random.default_rng(5)
    g = nu_graph()
    tech = next(n for n in g.nodes("building")
                if g.node(n).get("label") == "Northwestern University Technological Institute")
    Q = wkt.loads(g.node(tech)["polygon"])  # big, asymmetric E-shaped footprint
    T = _random_similarity(rng, mirror=True)
    P = T.apply_geom(Q)
    r = register_polygons(P, Q, allow_mirror=True, prior_rotation=None)
    assert r.transform.mirror and r.iou >= 0.95
    plain = register_polygons(P, Q, allow_mirror=False, prior_rotation=None)
    assert plain.iou < r.iou - 0.05  # without mirroring the shape cannot be matched


@pytest.mark.slow
def test_campus_floor_polygons_recovered(campus):
    rng = np.random.default_rng(2)
    floors = [wkt.loads(campus.node(f)["polygon"]) for f in campus.nodes("floor")]
    assert len(floors) == 3
    for Q in floors[:2] if floors[0].equals(floors[2]) else floors:
        T = _random_similarity(rng)
        P = _noisy(T.apply_geom(Q), rng, 0.003)
        r = register_polygons(P, Q, prior_rotation=None)
        assert iou(r.transform.apply_geom(T.apply_geom(Q)), Q) >= 0.95


def test_prior_rotation_breaks_symmetry():
    """A rectangular building fits at θ and θ+π: the prior (plan drawn north-up) decides."""
    Q = shapely.box(0, 0, 40, 12)
    Q = Similarity(0.0, 1.0, 5e5, 4.6e6).apply_geom(Q)
    P = Similarity(0.05, 0.98, -20, -6).apply_geom(shapely.box(0, 0, 40, 12))
    r = register_polygons(P, Q, prior_rotation=0.0)
    assert r.iou > 0.97
    assert abs(math.atan2(math.sin(r.transform.theta), math.cos(r.transform.theta))) < 0.2
    flipped = register_polygons(P, Q, prior_rotation=math.pi)
    assert abs(abs(flipped.transform.theta) - math.pi) < 0.2 or abs(
        math.atan2(math.sin(flipped.transform.theta - math.pi),
                   math.cos(flipped.transform.theta - math.pi))) < 0.2


def test_fixed_scale():
    Q = _footprints(1, seed=9)[0]
    T = Similarity(1.0, 1.0, 300.0, -200.0)
    r = register_polygons(T.apply_geom(Q), Q, allow_scale=False, prior_rotation=None)
    assert r.transform.scale == pytest.approx(1.0)
    assert r.iou >= 0.97


def test_bad_polygons():
    with pytest.raises(ValueError):
        register_polygons(shapely.Polygon(), shapely.box(0, 0, 1, 1))
    with pytest.raises(ValueError):
        register_polygons(shapely.LineString([(0, 0), (1, 1)]), shapely.box(0, 0, 1, 1))


@pytest.mark.slow
def test_partial_plan_needs_a_fixed_scale():
    """A plan covering 80 % of a building: with free scale a blown-up fit can beat the true
    placement on IoU; with the plan's scale fixed the placement is right (docs/mapping.md)."""
    rng = np.random.default_rng(0)
    errs = []
    for Q in _footprints(6, seed=21):
        minx, miny, maxx, maxy = Q.bounds
        part = Q.intersection(shapely.box(minx, miny, minx + 0.8 * (maxx - minx), maxy))
        if part.geom_type != "Polygon":
            continue
        T = Similarity(float(rng.uniform(-3, 3)), 1.0, *rng.uniform(-1e3, 1e3, 2))
        r = register_polygons(T.apply_geom(part), Q, allow_scale=False, prior_rotation=None)
        true = np.asarray(part.exterior.coords)
        est = r.transform.apply(T.apply(true))
        errs.append(float(np.mean(np.hypot(*(est - true).T))) / math.sqrt(Q.area))
        bounded = register_polygons(T.apply_geom(part), Q, prior_rotation=None,
                                    scale_bounds=(0.9, 1.1))
        assert 0.9 - 1e-9 <= bounded.transform.scale <= 1.1 + 1e-9
    # vertex error relative to the building's size: mostly exact; a cut-off plan of some
    # shapes slides along the footprint (IoU cannot tell), never a gross misfit
    assert len(errs) >= 4 and float(np.median(errs)) < 0.01 and max(errs) < 0.25, errs
