"""Preprocessing of floor-plan images: load, composite, downscale, colour clustering, binarize.

Everything here works on a *working raster*: the plan downscaled to a working resolution
(`work_px_per_m`, capped by `max_pixels`), so that a 64 Mpx CAD plan and a 3 Mpx venue map
cost about the same. Thin lines survive the downscaling because the ink (line) mask is
computed at full resolution and downscaled as a coverage fraction, not as colours.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

from signloc.errors import SignlocError


@dataclass
class Raster:
    """The plan at working resolution.

    ``rgb`` (H×W×3 uint8, composited on white), ``ink`` (H×W float32 in [0, 1]: share of
    line pixels), ``scale`` (working px per original px), ``px_per_m`` (working px per metre).
    """

    rgb: np.ndarray
    ink: np.ndarray
    scale: float
    px_per_m: float
    original_shape: tuple[int, int]
    ink_threshold: int = 128


def load_rgb(path: str | Path) -> np.ndarray:
    """Read an image (any mode PIL reads: palette, RGBA, grey) composited onto white, RGB uint8."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.exists():
        raise SignlocError("file not found", path=p)
    old = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = 400_000_000  # CAD plans reach 65 Mpx; still refuse absurd files
    try:
        with Image.open(p) as im:
            im.load()
            if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
                arr = np.asarray(im.convert("RGBA"))
            else:
                arr = np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise SignlocError(f"not a readable image ({exc})", path=p) from None
    except Image.DecompressionBombError as exc:
        raise SignlocError(f"image too large ({exc})", path=p) from None
    finally:
        Image.MAX_IMAGE_PIXELS = old
    if arr.ndim != 3 or arr.shape[0] < 8 or arr.shape[1] < 8:
        raise SignlocError(f"image too small ({arr.shape[1]}x{arr.shape[0]})", path=p)
    if arr.shape[2] == 3:
        return np.ascontiguousarray(arr)
    return composite_white(arr)


def composite_white(rgba: np.ndarray, rows: int = 1024) -> np.ndarray:
    """Alpha-composite RGBA onto white in row blocks (integer maths, bounded memory)."""
    h, w = rgba.shape[:2]
    out = np.empty((h, w, 3), np.uint8)
    for r0 in range(0, h, rows):
        blk = rgba[r0:r0 + rows].astype(np.uint16)
        a = blk[..., 3:4]
        out[r0:r0 + rows] = ((blk[..., :3] * a + 255 * (255 - a) + 127) // 255).astype(np.uint8)
    return out


def ink_score(rgb: np.ndarray) -> np.ndarray:
    """Distance from white in the whitest channel (255 − min(R, G, B)), uint8.

    Black, dark grey and saturated CAD line colours (cyan, magenta, green) score high; the
    light fills of venue maps (grey rooms, pastel corridors) and shadows score low.
    """
    return (255 - rgb.min(axis=2)).astype(np.uint8)


def otsu_ink_threshold(score: np.ndarray, lo: int = 48, hi: int = 128,
                       min_layer: float = 0.25) -> int:
    """The ink threshold from an ink-score histogram (any shape of array), in [lo, hi].

    Otsu's split `t` of the non-white pixels (score ≥ 16) falls between the light fills
    and the strokes. It is used when the strokes lighter than `hi` are a drawn layer of
    their own — at least `min_layer` times as many pixels as the darker ones (walls or
    partitions drawn in grey, RGB 153: score 102) — and not just the anti-aliased rims of
    dark lines; otherwise `hi` (the former fixed default) is kept.
    """
    flat = score.ravel()
    step = max(1, flat.size // 4_000_000)
    hist = np.bincount(flat[::step], minlength=256).astype(np.float64)
    hist[:16] = 0
    if hist.sum() == 0:
        return hi
    levels = np.arange(256, dtype=np.float64)
    w0 = np.cumsum(hist)
    m0 = np.cumsum(hist * levels)
    total, mtot = w0[-1], m0[-1]
    w1 = total - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mtot * w0 / total - m0) ** 2 / (w0 * w1)
    between[~np.isfinite(between)] = 0
    t = int(min(hi, max(lo, int(np.argmax(between)) + 1)))
    if hist[t:hi].sum() >= min_layer * hist[hi:].sum():
        return t
    return hi


def working_raster(rgb: np.ndarray, px_per_m: float, work_px_per_m: float,
                   max_pixels: int, ink_threshold: int | None = None) -> Raster:
    """Downscale to the working resolution; the ink mask is taken at full resolution first
    (`ink_threshold` None: chosen from the image, `otsu_ink_threshold`)."""
    import cv2

    h, w = rgb.shape[:2]
    scale = min(1.0, work_px_per_m / px_per_m, float(np.sqrt(max_pixels / (h * w))))
    score = ink_score(rgb)
    if ink_threshold is None:
        # grey strokes (walls in RGB 153) are found by the threshold of the grey pixels;
        # coloured pixels keep the fixed one (a pale corridor fill is not a line)
        grey = (rgb.max(axis=2).astype(np.int16) - rgb.min(axis=2)) < 40
        ink_threshold = otsu_ink_threshold(score[grey]) if grey.any() else 128
        ink_full = np.where(grey, score >= ink_threshold, score >= 128).astype(np.uint8) * 255
        del grey
    else:
        ink_full = (score >= ink_threshold).astype(np.uint8) * 255
    del score
    if scale < 0.999:
        size = (max(8, round(w * scale)), max(8, round(h * scale)))
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        ink = cv2.resize(ink_full, size, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        scale = size[0] / w
    else:
        small, ink, scale = rgb, ink_full.astype(np.float32) / 255.0, 1.0
    ink[light_fill(small, px_per_m * scale)] = 0.0
    return Raster(small, ink, scale, px_per_m * scale, (h, w), int(ink_threshold))


def light_fill(rgb: np.ndarray, px_per_m: float, min_width_m: float = 0.6) -> np.ndarray:
    """Bright, strongly saturated fill (a pure-yellow corridor) wider than `min_width_m`:
    it scores as ink by the fixed rule (255 − min(RGB) ≥ 128: yellow ≈ 180) but is no
    line; thin strokes of such colours (cyan CAD layers) are kept as ink. (Pastel fills
    score under 128 and are left to the threshold.)"""
    mx = rgb.max(axis=2).astype(np.int16)
    mn = rgb.min(axis=2).astype(np.int16)
    luma = rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    cand = ((mx - mn) > 0.18 * np.maximum(mx, 1)) & (luma >= 170) & (mn < 128)
    if not cand.any():
        return cand
    return _wide(cand, 0.5 * min_width_m * px_per_m)


def check_not_blank(raster: Raster, path: str | Path | None) -> None:
    """Refuse plans with (almost) no lines, or plans that are (almost) all ink."""
    share = float((raster.ink > 0.25).mean())
    std = float(raster.rgb.std())
    if share > 0.85:
        raise SignlocError(f"plan is {share:.0%} ink (all black or inverted?)", path=path)
    if std < 2.0 or share < 1e-4:
        raise SignlocError("blank plan: no lines or colours found", path=path)


def parse_color(value: str | list | tuple, key: str = "walkable_color") -> tuple[int, int, int]:
    """'#rrggbb' or [r, g, b] → an RGB tuple; a SignlocError naming `key` otherwise."""
    if isinstance(value, str):
        s = value.strip().lstrip("#")
        if len(s) == 6:
            try:
                return tuple(int(s[i:i + 2], 16) for i in (0, 2, 4))  # type: ignore[return-value]
            except ValueError:
                pass
    elif isinstance(value, (list, tuple)) and len(value) == 3:
        if all(isinstance(v, (int, float)) and 0 <= v <= 255 for v in value):
            return tuple(int(v) for v in value)  # type: ignore[return-value]
    raise SignlocError(f"not a colour: {value!r} (use '#rrggbb' or [r, g, b])", key=key)


def color_mask(rgb: np.ndarray, color: tuple[int, int, int], tol: float) -> np.ndarray:
    """Pixels within `tol` (Euclidean RGB distance) of `color` (per-channel squared-difference
    lookup tables: three gathers instead of full int32 arithmetic)."""
    v = np.arange(256, dtype=np.int32)
    d2 = np.zeros(rgb.shape[:2], np.int32)
    for ch in range(3):
        lut = (v - int(round(float(color[ch])))) ** 2
        d2 += lut[rgb[..., ch]]
    return d2 <= tol * tol


def detect_walkable_color(rgb: np.ndarray, ink: np.ndarray, px_per_m: float, tol: float,
                          min_area_m2: float = 40.0) -> tuple[int, int, int] | None:
    """The walkable colour of a venue map, or None for a plain line plan.

    Candidates are the frequent *saturated* fill colours (quantized RGB bins). The walkable
    one is the colour whose largest connected region is big, most elongated/branched
    (corridor networks: large perimeter for their area) and bounded by drawn lines (walls),
    rather than compact room fills or open ground (lawns, courtyards) outside.
    """
    step = max(1, int(px_per_m // 4))  # ~4 px/m is plenty to pick a fill colour
    if step > 1:
        rgb, ink, px_per_m = rgb[::step, ::step], ink[::step, ::step], px_per_m / step
    hsv_max = rgb.max(axis=2).astype(np.int32)
    hsv_min = rgb.min(axis=2).astype(np.int32)
    sat = (hsv_max - hsv_min) / np.maximum(hsv_max, 1)
    # walkable fills are light (lines and labels must read on them): luma ≥ 170
    luma = rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    cand = (sat > 0.18) & (hsv_max > 110) & (luma >= 170)
    # fills, not strokes: a saturated *line* colour (CAD layers) is thin, a fill is wide;
    # a bright saturated fill (pure yellow) scores as ink, so ink alone cannot tell them
    cand &= (ink < 0.5) | _wide(cand, 0.25 * px_per_m)
    if cand.mean() < 0.003:
        return None
    q = (rgb[cand] // 16).astype(np.int32)
    keys = q[:, 0] * 256 + q[:, 1] * 16 + q[:, 2]
    bins, counts = np.unique(keys, return_counts=True)
    order = np.argsort(-counts)
    min_px = min_area_m2 * px_per_m ** 2
    best, best_score = None, 0.0
    tried: list[np.ndarray] = []
    pix = rgb[cand]
    near_ink = ndi.binary_dilation(ink >= 0.5, iterations=2)
    for b in bins[order[:8]]:
        if counts[bins == b][0] < min_px * 0.5:
            break
        mean = pix[keys == b].mean(axis=0)
        if any(np.linalg.norm(mean - t) < tol for t in tried):
            continue
        tried.append(mean)
        # scored as the pipeline will use it: closed over the thin strokes drawn across it
        # (a corridor cut into pieces by fire doors and door swings is one network)
        m = bridge_strokes(color_mask(rgb, tuple(mean), tol), ink, px_per_m)
        lab, n = ndi.label(m)
        if n == 0:
            continue
        sizes = np.bincount(lab.ravel())[1:]
        k = int(np.argmax(sizes)) + 1
        area = float(sizes[k - 1])
        if area < min_px:
            continue
        comp = lab == k
        edge = comp ^ ndi.binary_erosion(comp)
        perim = float(edge.sum())
        branching = perim / (2.0 * np.sqrt(np.pi * area))  # 1 for a disc, large for networks
        # corridors are bounded by drawn walls; lawns, courtyards and streets are not
        walled = float(near_ink[edge].mean()) if perim else 0.0
        score = area * branching * walled ** 2
        if comp[0].any() or comp[-1].any() or comp[:, 0].any() or comp[:, -1].any():
            score *= 0.5  # open ground runs off the map; a corridor only where it is cropped
        if score > best_score:
            best, best_score = tuple(int(round(v)) for v in mean), score
    return best  # type: ignore[return-value]


def bridge_strokes(mask: np.ndarray, ink: np.ndarray, px_per_m: float,
                   bridge_m: float = 0.25) -> np.ndarray:
    """`mask` closed (disc of `bridge_m`, at least 1.5 px) over the ink drawn across it:
    thin strokes on a fill (fire doors, door swings, segment lines) do not cut it."""
    import cv2

    k = disk(max(1.5, bridge_m * px_per_m)).astype(np.uint8)
    closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, k).astype(bool)
    return mask | (closed & (ink > 0))


def _wide(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """Pixels of `mask` that survive an opening with a disc of `radius_px` (fills, not lines)."""
    import cv2

    k = disk(max(1.0, radius_px)).astype(np.uint8)
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)


def erase_boxes(mask: np.ndarray, quads: list[np.ndarray], grow_px: float = 1.0) -> np.ndarray:
    """Clear text boxes (quads in working pixels, x/y order) from a mask, slightly grown."""
    import cv2

    if not quads:
        return mask
    out = mask.astype(np.uint8).copy()
    for q in quads:
        q = np.asarray(q, np.float64)
        c = q.mean(axis=0)
        d = q - c
        n = np.linalg.norm(d, axis=1, keepdims=True)
        q2 = c + d * (1 + grow_px / np.maximum(n, 1e-6))
        cv2.fillPoly(out, [np.round(q2).astype(np.int32)], 0)
    return out.astype(bool)


def remove_small_components(mask: np.ndarray, max_extent_px: float) -> np.ndarray:
    """Drop connected components whose bounding box diagonal is under `max_extent_px`."""
    lab, n = ndi.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        return mask
    objs = ndi.find_objects(lab)
    keep = np.zeros(n + 1, bool)
    for i, sl in enumerate(objs, start=1):
        dy = sl[0].stop - sl[0].start
        dx = sl[1].stop - sl[1].start
        keep[i] = (dx * dx + dy * dy) ** 0.5 >= max_extent_px
    return keep[lab]


def fill_thin_holes(mask: np.ndarray, max_half_width_px: float) -> np.ndarray:
    """Fill enclosed background regions narrower than 2·`max_half_width_px` (outlined walls).

    CAD plans draw walls as outlines; the inside of an outline is a thin enclosed region
    (its largest inscribed radius is under half a wall thickness), whereas rooms are wide.
    """
    import cv2

    bg = ~mask
    lab, n = ndi.label(bg)
    if n == 0:
        return mask
    # a region survives an erosion by r (slightly more than the half-width) iff it is wider
    r = max(1, int(np.floor(max_half_width_px)) + 1)
    core = cv2.erode(bg.astype(np.uint8), disk(r).astype(np.uint8)).astype(bool)
    wide = np.zeros(n + 1, bool)
    wide[np.unique(lab[core])] = True
    fill = ~wide
    fill[0] = False
    # never fill the background that touches the border
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    fill[border] = False
    return mask | fill[lab]


def fill_outline_walls(filled: np.ndarray, px_per_m: float, wall_max_thickness_m: float,
                       min_len_m: float = 1.5, max_hatch_share: float = 0.35) -> np.ndarray:
    """Fill the inside of outlined walls that a leak keeps open (a door cut or a pixel lost
    in downscaling leaves the outline unclosed, so `fill_thin_holes` cannot fill it): the
    background channels narrower than `wall_max_thickness_m` (removed by an opening with
    that disc) that are long (`min_len_m`) and thin for their extent — but not the gaps of
    hatching, where such channels crowd (`max_hatch_share` of a 1.5 m window)."""
    import cv2

    r = max(1, int(round(0.5 * wall_max_thickness_m * px_per_m)))
    bg = (~filled).astype(np.uint8)
    opened = cv2.morphologyEx(bg, cv2.MORPH_OPEN, disk(r).astype(np.uint8)).astype(bool)
    thin = (bg > 0) & ~opened
    lab, n = ndi.label(thin, structure=np.ones((3, 3)))
    if n == 0:
        return filled
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    keep = np.zeros(n + 1, bool)
    L = min_len_m * px_per_m
    for i, sl in enumerate(ndi.find_objects(lab), start=1):
        if sl is None:
            continue
        h, w = sl[0].stop - sl[0].start, sl[1].stop - sl[1].start
        # long, and no wider on average than a wall (rings and L shapes included)
        keep[i] = max(h, w) >= L and sizes[i] <= 1.2 * (2 * r + 1) * (h + w)
    cand = keep[lab]
    if not cand.any():
        return filled
    win = int(1.5 * px_per_m) | 1
    cand &= cv2.blur(cand.astype(np.float32), (win, win)) < max_hatch_share
    return filled | cand


def _gap_runs(ink: np.ndarray, gap_px: float) -> np.ndarray:
    """For each background pixel of `ink`, the length of its run along the row when that
    run is no longer than `gap_px` with ink at both ends (not the image edge), unless the
    runs beyond both bounding strokes are that short too (three gaps in a row: hatching
    or stair treads, not the two faces of a wall); 0 elsewhere."""
    h, w = ink.shape
    bg = np.zeros((h, w + 2), np.int8)
    bg[:, 1:-1] = ~ink
    d = np.diff(bg, axis=1)
    rows, starts = np.nonzero(d == 1)
    ends = np.nonzero(d == -1)[1]  # paired with the starts: both in row-major order
    length = ends - starts
    short = length <= gap_px
    bounded = (starts > 0) & (ends < w)
    same_prev = np.r_[False, rows[1:] == rows[:-1]]
    same_next = np.r_[rows[:-1] == rows[1:], False]
    prev_short = same_prev & np.r_[False, short[:-1]]
    next_short = same_next & np.r_[short[1:], False]
    keep = short & bounded & ~(prev_short & next_short)
    out = np.zeros((h, w + 1), np.int32)
    out[rows[keep], starts[keep]] = length[keep]  # a pixel starts one run at most,
    out[rows[keep], ends[keep]] -= length[keep]  # and ends one, never both (ink between)
    return np.cumsum(out, axis=1)[:, :w]


def _parallel(gaps: np.ndarray, n: int, tol_px: float) -> np.ndarray:
    """Pixels of windows of `n` rows (down the columns) that lie wholly in gaps whose
    width (`_gap_runs`) varies by no more than `tol_px` over the window: two strokes side
    by side, parallel (a wedge between two lines at an angle widens)."""
    import cv2

    k = np.ones((n, 1), np.uint8)
    g = gaps.astype(np.float32)
    # explicit anchors (the default centre is off by one for even n): a window starts at
    # its row (erode/dilate look down), and the mark goes back up over the same n rows
    lo = cv2.erode(g, k, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    hi = cv2.dilate(g, k, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    ok = ((lo > 0) & (hi - lo <= tol_px)).astype(np.uint8)
    return cv2.dilate(ok, k, anchor=(0, n - 1), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0) > 0


def fill_double_outlines(filled: np.ndarray, px_per_m: float, wall_max_thickness_m: float,
                         min_len_m: float = 0.5) -> np.ndarray:
    """Fill walls drawn as two parallel outlines with blank paper between (CAD drawings)
    where the outline is not closed, so `fill_thin_holes` leaves its inside open: the
    background between two strokes at most `wall_max_thickness_m` apart across (rows for
    vertical walls, columns for horizontal ones) that run on side by side and parallel
    (the gap's width within 1.5 px or a tenth of it) for `min_len_m` along the wall. A
    door opening stays open (nothing bounds it across the wall, and its jambs are
    shorter than `min_len_m`), so do corridors and rooms (wider than a wall), hatching
    (`_gap_runs`) and the wedges between crossing lines (a lift's cross). Walls at other
    angles than the image axes are not filled."""
    gap = wall_max_thickness_m * px_per_m
    n = max(3, int(round(min_len_m * px_per_m)))
    tol = max(1.5, 0.1 * gap)
    along_v = _parallel(_gap_runs(filled, gap), n, tol)
    along_h = _parallel(_gap_runs(filled.T, gap), n, tol).T
    return filled | along_v | along_h


def disk(radius_px: float) -> np.ndarray:
    """A disc structuring element of the given radius (at least 3×3)."""
    r = max(1, int(round(radius_px)))
    y, x = np.ogrid[-r:r + 1, -r:r + 1]
    return (x * x + y * y) <= r * r + 0.5


def walls_from_ink(ink: np.ndarray, px_per_m: float, wall_min_thickness_m: float,
                   wall_max_thickness_m: float, clutter_m: float,
                   text_quads: list[np.ndarray] | None = None,
                   scale: float = 1.0, *, outline_walls: bool | str,
                   double_walls: bool | str) -> tuple[np.ndarray, np.ndarray]:
    """Binarize the ink and keep the walls: (lines, walls), both bool H×W.

    `lines` is every stroke (text and clutter removed) — used for symbols such as stair
    hatching; `walls` keeps only strokes at least `wall_min_thickness_m` thick, after
    outlined walls are filled, so that door arcs, furniture and hatching drop out.
    `scale` (working px per original px) lowers the coverage threshold so that one-pixel
    lines of a strongly downscaled plan survive. `outline_walls` fills leaky wall outlines
    (`fill_outline_walls`); "auto" does so for plans downscaled more than 2× (CAD drawings,
    whose outlines leak after downscaling), where small symbols no longer form channels.
    `double_walls` fills walls drawn as two parallel outlines (`fill_double_outlines`);
    "auto", like `outline_walls`, for plans downscaled more than 2× (CAD sheets drawn in
    thin lines: at full resolution a thick wall with a thin line beside it — a lift car
    in its shaft — is no double outline, and rendered and venue plans draw walls solid).
    Neither has a default here: their defaults are `FloorplanParams`'s.
    """
    raw = ink >= min(0.2, 0.6 * scale)
    in_text = None
    if text_quads:
        in_text = ~erase_boxes(np.ones(raw.shape, bool), text_quads,
                               grow_px=max(1.0, 0.1 * px_per_m))
    lines = raw & ~in_text if in_text is not None else raw
    lines = remove_small_components(lines, clutter_m * px_per_m)
    # walls come from all strokes: a text box that overlaps a wall must not cut it;
    # what of the text survives as "wall" is dropped below
    src = remove_small_components(raw, clutter_m * px_per_m) if in_text is not None else lines
    filled = fill_thin_holes(src, 0.5 * wall_max_thickness_m * px_per_m)
    if outline_walls is True or (outline_walls == "auto" and scale < 0.5):
        filled = fill_outline_walls(filled, px_per_m, wall_max_thickness_m)
    if double_walls is True or (double_walls == "auto" and scale < 0.5):
        filled = fill_double_outlines(filled, px_per_m, wall_max_thickness_m)
    k = wall_min_thickness_m * px_per_m
    if k >= 1.5:
        size = int(round(k))
        walls = ndi.binary_opening(filled, structure=np.ones((size, size), bool))
    else:
        walls = filled
    walls = remove_small_components(walls, clutter_m * px_per_m)
    if in_text is not None and in_text.any():
        lab, n = ndi.label(walls, structure=np.ones((3, 3)))
        if n:
            tot = np.bincount(lab.ravel(), minlength=n + 1)
            txt = np.bincount(lab[in_text], minlength=n + 1)
            drop = txt >= 0.6 * np.maximum(tot, 1)
            drop[0] = False
            walls &= ~drop[lab]
    return lines, walls


#: a room fill colour's tolerance (Euclidean RGB distance)
ROOM_FILL_TOL = 8.0


def room_fill_mask(rgb: np.ndarray, ink: np.ndarray, walkable: np.ndarray,
                   tol: float = ROOM_FILL_TOL,
                   min_share: float = 0.01, max_colors: int = 8,
                   colors: list[np.ndarray] | None = None) -> np.ndarray:
    """Pixels of the uniform room fills of a venue map (`colors`, by default
    `room_fill_colors`; each within `tol`), less the walkable ones."""
    out = np.zeros(rgb.shape[:2], bool)
    if colors is None:
        colors = room_fill_colors(rgb, ink, walkable, tol, min_share, max_colors)
    for mean in colors:
        out |= color_mask(rgb, tuple(mean), tol)
    return out & ~walkable


def room_fill_colors(rgb: np.ndarray, ink: np.ndarray, walkable: np.ndarray, tol: float = ROOM_FILL_TOL,
                     min_share: float = 0.01, max_colors: int = 8) -> list[np.ndarray]:
    """The uniform room fill colours of a venue map (colour clustering), most frequent first.

    The frequent colours (bins of 8 levels per channel, then their mean colour; bins closer
    than `tol` merged) among drawn, non-line, non-walkable pixels — grey rooms, pastel
    shops — each cover at least `min_share` of the drawn area; gradients (shadows,
    anti-aliasing) do not, so they stay out of the rooms. Binning keeps JPEG noise in.
    """
    score = 255 - rgb.min(axis=2).astype(np.int32)
    cand = (score >= 10) & (ink < 0.2) & ~walkable
    if not cand.any():
        return []
    step = 3 if cand.size > 2_000_000 else 1  # colour statistics need no full raster
    px = rgb[::step, ::step][cand[::step, ::step]].astype(np.int32)
    q = px >> 3
    keys = (q[:, 0] << 10) | (q[:, 1] << 5) | q[:, 2]
    vals, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    # the centre of a bin is its most frequent exact colour (a mean would drift towards
    # the gradients — shadows — that share the bin)
    exact = (px[:, 0] << 16) | (px[:, 1] << 8) | px[:, 2]
    order_px = np.lexsort((exact, inv))
    ex_sorted, bin_sorted = exact[order_px], inv[order_px]
    brk = np.flatnonzero(np.r_[True, (ex_sorted[1:] != ex_sorted[:-1]) | (bin_sorted[1:] != bin_sorted[:-1])])
    run = np.diff(np.r_[brk, len(ex_sorted)])
    mode = np.zeros(len(vals), np.int64)
    best = np.zeros(len(vals), np.int64)
    for b_, e_, n_ in zip(bin_sorted[brk], ex_sorted[brk], run, strict=True):
        if n_ > best[b_]:
            best[b_], mode[b_] = n_, e_
    sums = np.c_[(mode >> 16) & 255, (mode >> 8) & 255, mode & 255].astype(np.float64) * counts[:, None]
    order = np.argsort(-counts)
    total = float(len(px))
    chosen: list[np.ndarray] = []
    for k in order:
        if counts[k] < min_share * total or len(chosen) >= max_colors:
            break
        mean = sums[k] / counts[k]
        if any(np.linalg.norm(mean - c) < tol for c in chosen):
            continue
        chosen.append(mean)
    return chosen


def faint_strokes(rgb: np.ndarray, px_per_m: float, contrast: float = 30.0,
                  width_m: float = 0.15) -> np.ndarray:
    """Thin strokes lighter than the ink threshold: pixels at least `contrast` luma levels
    darker than the lightest pixel within `width_m` (a black-hat). Light partitions of a
    venue map (grey lines between grey rooms) are strokes; the blur and JPEG noise of a
    fill (a few levels) are not."""
    import cv2

    luma = (rgb @ np.array([0.299, 0.587, 0.114], np.float32)).astype(np.float32)
    k = disk(max(2.0, width_m * px_per_m)).astype(np.uint8)
    return cv2.morphologyEx(luma, cv2.MORPH_BLACKHAT, k) >= contrast
