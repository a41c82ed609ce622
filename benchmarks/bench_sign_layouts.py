"""Sign layouts of real wayfinding signs, rendered, read end to end (OCR included), no map.

The layouts the real photos we do not have show (issue 8): hospital directories with many
rows and rules, a header arrow above a rule, arrows right of the text, two columns (with
and without a rule between them), distances and walking times, "You are here" and "You
are in ZONE F", WC/lift rows, finger-posts (the blade's point is the arrow), Swiss-style
hiking blades with several destinations and times, circled arrows, grouped arrows,
two-row names, pictograms, column arrows (an arrow alone on a row serving the names listed
below it on its side, thin chevrons or filled arrows). Each case is scored like the real
photos (`score_image`); the report lists every case that is not read exactly. 1280×720
frames.

Run with ``python -m benchmarks --only sign_layouts`` (2 to 3 min with
OMP_NUM_THREADS=1 on a 2-core machine shared with other jobs: 120 s and 192 s, 2026-12), or
``python -m benchmarks.bench_sign_layouts [--out DIR]`` to keep the rendered frames in DIR.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from signloc.sim import render_signs as R

Case = tuple[str, np.ndarray, dict[str, str]]


def _rows_panel(rows: list[tuple[str, str | None]], scheme: int = 2, H: int = 30, rules: tuple[int, ...] = (),
                side: str = "left", headers: tuple[int, ...] = ()) -> np.ndarray:
    """A directory panel: one row per (text, direction or None); a rule after the rows in
    `rules`; arrows left or right of the text, or on the side they point to (`both`)."""
    import cv2

    bg, fg = R.SCHEMES[scheme]
    f = R._Font("DejaVuSans.ttf", H)
    pad, pitch, aw = int(H * 0.9), int(H * 2.0), int(H * 2.6)
    W = 2 * pad + aw + max(f.size(t)[0] for t, _ in rows) + (aw if side == "both" else 0)
    p = np.empty((2 * pad + pitch * len(rows), W, 3), np.uint8)
    p[:] = bg
    for i, (text, d) in enumerate(rows):
        top = pad + i * pitch
        right = side == "right" or (side == "both" and d is not None and "RIGHT" in d)
        if d:
            ax = W - pad - aw / 2 if right else pad + H * 0.85
            length = H * (2.0 if i in headers else 1.5)
            R.fill_poly(p, R.arrow_polygon((ax, top + H / 2), length, R.direction_image_angle(d)), fg)
        if text:
            p = f.draw(p, text, pad if side == "right" else pad + aw, top, fg)
        if i in rules:
            y = int(top + H + (pitch - H) / 2)
            cv2.line(p, (pad // 2, y), (W - pad // 2, y), fg, max(2, H // 10), cv2.LINE_AA)
    return p


def _columns_panel(rows: list[tuple[tuple[str, str], tuple[str, str]]], rule: bool, H: int = 30) -> np.ndarray:
    """Two columns, each row's arrows on the outer sides; a vertical rule between them or not."""
    import cv2

    bg, fg = R.SCHEMES[0]
    f = R._Font("DejaVuSans.ttf", H)
    pad, pitch, aw = int(H * 0.9), int(H * 2.0), int(H * 2.6)
    W = 2 * (2 * pad + aw + max(f.size(t)[0] for row in rows for t, _ in row))
    p = np.empty((2 * pad + pitch * len(rows), W, 3), np.uint8)
    p[:] = bg
    for i, ((lt, ld), (rt, rd)) in enumerate(rows):
        top = pad + i * pitch
        for x, d in ((pad + H * 0.85, ld), (W - pad - H * 0.85, rd)):
            R.fill_poly(p, R.arrow_polygon((x, top + H / 2), H * 1.5, R.direction_image_angle(d)), fg)
        p = f.draw(p, lt, pad + aw, top, fg)
        p = f.draw(p, rt, W - pad - aw - f.size(rt)[0], top, fg)
    if rule:
        cv2.line(p, (W // 2, pad // 2), (W // 2, p.shape[0] - pad // 2), fg, 3)
    return p


def _hiking(blades: list[tuple[str, list[str]]], seed: int, th: int) -> tuple[np.ndarray, dict[str, str]]:
    """Yellow hiking blades on a pole, each with several "destination time" rows."""
    import cv2

    rng = np.random.default_rng(seed)
    img = R._background(720, 1280, rng)
    f = R._Font("DejaVuSans-Bold.ttf", th)
    cv2.rectangle(img, (632, 60), (648, 720), (90, 90, 90), -1)
    y, want = 120, {}
    for d, rows in blades:
        pitch = int(th * 1.7)
        bh = pitch * len(rows) + int(th * 0.8)
        point = int(bh * 0.4)
        length = max(f.size(r)[0] for r in rows) + th * 3 + point
        x0 = 640 - length + th if d == "LEFT" else 640 - th
        x1, ym = x0 + length, y + bh // 2
        if d == "LEFT":
            poly = [(x0, ym), (x0 + point, y), (x1, y), (x1, y + bh), (x0 + point, y + bh)]
        else:
            poly = [(x0, y), (x1 - point, y), (x1, ym), (x1 - point, y + bh), (x0, y + bh)]
        cv2.fillPoly(img, [np.array(poly, np.int32)], (20, 200, 250), cv2.LINE_AA)
        tx = x0 + point + th // 2 if d == "LEFT" else x0 + th
        for i, r in enumerate(rows):
            img = f.draw(img, r, tx, y + th // 2 + i * pitch, (20, 20, 20))
            want[" ".join(w for w in r.split() if not any(c.isdigit() for c in w) and w not in ("h", "min"))] = d
        y += bh + th
    return R.degrade(img, rng, blur=0.6, noise=3), want


def _scene(panel: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img, _, _ = R.place_in_scene(panel, rng, size=(1280, 720), width_frac=(0.4, 0.6), distractor=0.0)
    return R.degrade(img, rng, blur=0.6, noise=3)


DIRECTORY = [("Radiology", "LEFT"), ("Outpatients", "LEFT"), ("Cardiology", "RIGHT"), ("Main Entrance", "STRAIGHT"),
             ("Pharmacy", "RIGHT"), ("Cafeteria", "LEFT"), ("Physiotherapy", "STRAIGHT"), ("Blood Tests", "RIGHT")]
COLUMNS = [(("Gates A1-A10", "LEFT"), ("Baggage claim", "RIGHT")), (("Check-in", "STRAIGHT"), ("Car park", "RIGHT"))]
HOSPITAL = ["Radiology", "Outpatients", "Cardiology", "Pharmacy", "Chapel", "Restaurant", "Main Entrance", "Blood Tests"]


def _panels() -> Iterator[tuple[str, np.ndarray, dict[str, str]]]:
    yield "directory", _rows_panel(DIRECTORY, scheme=0, rules=(1, 3, 5)), dict(DIRECTORY)
    right = [("Wards 10-14", "RIGHT"), ("Maternity", "LEFT"), ("Lifts", "STRAIGHT"), ("Chapel", "LEFT")]
    yield "arrows-right", _rows_panel(right, side="right"), dict(right)
    header = [("", "LEFT"), ("Radiology", None), ("Outpatients", None), ("Pharmacy", None), ("", "RIGHT"),
              ("Cafeteria", None), ("Chapel", None)]
    yield "header", _rows_panel(header, scheme=0, rules=(0, 3, 4), headers=(0, 4)), {
        "Radiology": "LEFT", "Outpatients": "LEFT", "Pharmacy": "LEFT", "Cafeteria": "RIGHT", "Chapel": "RIGHT"}
    yield "columns", _columns_panel(COLUMNS, rule=True), {t: d for row in COLUMNS for t, d in row}
    yield "columns-no-rule", _columns_panel(COLUMNS, rule=False), {t: d for row in COLUMNS for t, d in row}
    dist = [("Library 200 m", "LEFT"), ("Museum 2 km", "RIGHT"), ("Station 30 min", "STRAIGHT"), ("Col 1 h 30", "RIGHT")]
    yield "distances", _rows_panel(dist, scheme=1, side="both"), {
        "Library": "LEFT", "Museum": "RIGHT", "Station": "STRAIGHT", "Col": "RIGHT"}
    yield "you-are-here", _rows_panel([("You are here", None), ("Radiology", "LEFT"), ("Pharmacy", "RIGHT")], scheme=0), {
        "Radiology": "LEFT", "Pharmacy": "RIGHT"}
    yield "you-are-in", _rows_panel([("You are in ZONE F", None), ("Zone G", "RIGHT"), ("Zone E", "LEFT")]), {
        "ZONE F": "LOCATIONAL", "Zone G": "RIGHT", "Zone E": "LEFT"}
    yield "wc-lift", _rows_panel([("WC", "LEFT"), ("Lift", "RIGHT"), ("Exit", "STRAIGHT")], scheme=0), {
        "WC": "LEFT", "Lift": "RIGHT", "Exit": "STRAIGHT"}


#: Column-arrow panels (`render_signs.render_column_panel`): (groups, stagger, header).
COLUMN_PANELS = [
    ([("LEFT", ["Food Court", "Library"]), ("RIGHT", ["Cinema", "Car Park", "Toilets"])], True, "ROUTE 7"),
    ([("RIGHT", ["Departures", "Check-in", "Car Park"]), ("LEFT", ["Arrivals", "Taxis"])], False, None),
    ([("STRAIGHT", ["Radiology", "Pharmacy"]), ("RIGHT", ["Cafeteria", "Chapel", "Outpatients"])], False, "Level 2"),
]


def column_cases() -> Iterator[Case]:
    """The column-arrow cases (`COLUMN_PANELS`, chevrons and filled arrows each, in a
    scene): (name, frame, {label: direction}); the pipeline's tests read them too."""
    for i, (groups, stagger, header) in enumerate(COLUMN_PANELS):
        for seed, chevrons in ((0, True), (1, False)):
            rng = np.random.default_rng(700 + 10 * i + seed)
            panel, cues = R.render_column_panel(groups, rng, stagger=stagger, chevrons=chevrons, header=header)
            yield f"column-arrows-{i}-{seed}", _scene(panel, seed), dict(cues)


def cases() -> Iterator[Case]:
    """Every case: (name, 1280×720 BGR frame, {label: direction})."""
    for name, panel, want in _panels():
        for seed in (0, 1):
            yield f"{name}-{seed}", _scene(panel, seed), want
    yield from column_cases()
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        labels = ["Mairie", "Gare SNCF", "Port de plaisance", "Musée"][: 2 + seed % 3]
        s = R.render_fingerpost([(lab, str(rng.choice(["LEFT", "RIGHT"]))) for lab in labels], rng, size=(1280, 720))
        yield f"finger-post-{seed}", s.image, dict(s.cues)
    for seed in range(2):
        blades = [("RIGHT", ["Lac Blanc 1 h 30", "Refuge du Col 45 min", "Chamonix 3 h"]),
                  ("LEFT", ["Le Tour 1 h 10", "Argentiere 2 h"])]
        img, want = _hiking(blades[:: 1 - 2 * seed], seed, th=22 + 4 * seed)
        yield f"hiking-{seed}", img, want
    for kind, first, layouts, extra in (("circled", 400, ["arrow-left", "grouped", "arrow-right"], {"circled": 1.0}),
                                        ("grouped", 500, ["grouped"] * 3, {}), ("icons", 200, ["icons"] * 3, {})):
        for seed, layout in enumerate(layouts):
            rng = np.random.default_rng(first + seed)
            cues, lay = R.random_sign_cues(HOSPITAL, rng, layout=layout)
            s = R.render_sign(cues, rng, size=(1280, 720), layout=lay, **extra)
            yield f"{kind}-{seed}", s.image, dict(s.cues)


def run(out: Path | None = None) -> dict[str, Any]:
    """Read every case with the default offline pipeline (no map); the evaluation and the
    cases not read exactly."""
    from signloc.config import load_config
    from signloc.eval.signs import evaluate
    from signloc.signs.pipeline import SignPipeline

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    results, truth = {}, {}
    for name, img, want in cases():
        if out is not None:
            import cv2

            out.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(out / f"{name}.png"), img)
        r = pipe.process_array(img, name)
        results[name], truth[name] = (r.cues, r.skipped, r.error), list(want.items())
    ev = evaluate(results, truth)
    return {"evaluation": ev, "imperfect": ev.details()}


def main(out_dir: str | os.PathLike[str] | None = None, keep: Path | None = None) -> dict[str, Any]:
    """Run the benchmark (``python -m benchmarks --only sign_layouts``), print the table and
    the cases not read exactly, return the figures (`python -m benchmarks` writes them into
    `out_dir`, so it is not used here); `keep`: write the rendered frames there."""
    res = run(keep)
    print(res["evaluation"].table("offline (sign layouts)"))
    for line in res["imperfect"]:
        print(line)
    return {**res["evaluation"].summary(), "imperfect": res["imperfect"]}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="keep the rendered frames here")
    main(keep=ap.parse_args().out)
