"""The offline pipeline on real photos of wayfinding signs (../shared/data/signs)."""

from __future__ import annotations

import json

import pytest

from signloc.config import load_config
from signloc.eval.signs import evaluate_folders, score_image, top_direction
from signloc.graph.model import NavGraph
from signloc.labels import similarity
from signloc.signs.pipeline import SignPipeline

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def real(shared_data):
    folder = shared_data / "signs" / "easyocr_examples"
    ann = json.loads((folder / "annotations.json").read_text(encoding="utf-8"))
    g = NavGraph()
    labels = [lab for k, v in ann.items() if not k.startswith("_") for lab in v["text labels"]]
    labels += ["Gare du Nord", "Opéra", "Musée d'Orsay", "Busan"]  # places not on these signs
    for i, lab in enumerate(labels):
        g.add_node(i, "place", (float(i), 0.0, 0.0), label=lab)
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    return folder, ann, SignPipeline(cfg, g).prepare()


@pytest.mark.parametrize("image", ["french.jpg", "korean.png"])
def test_real_signposts(real, image):
    """Paris finger-post (5 blades, stroked arrows, pedestrian pictograms, a two-row label)
    and a Korean road sign: every destination with its direction."""
    folder, ann, pipe = real
    r = pipe.process(folder / image)
    truth = [(lab, d.upper()) for lab, d in ann[image]["text labels"].items()]
    s = score_image(image, r.cues, truth)
    assert s.exact, (s.errors, [(c.raw, c.directions) for c in r.cues])
    assert all(c.place is not None for c in r.cues)


#: Real cases the parser must keep reading (image → {label: direction}).
REAL_CASES = {
    "real_002.jpg": {"BORDEAUX": "LEFT", "gare SNCF": "RIGHT"},  # finger-post blades: the point is the arrow
    "real_010.jpg": {"Eventdock": "LEFT"},                  # painted arrow on a wall
    "real_007.jpg": {"Grand Ballroom": "LOCATIONAL"},       # a name on two rows of a plaque
    "real_005.jpg": {"Conference Room (South) 401,402,403": "LOCATIONAL"},  # rows set tight, unit numbers
    "korean.png": {"Seoul": "LEFT", "Pyeongyang": "RIGHT"},  # translations; the distance row's arrow
    "real_004.jpg": {"Information": "LOCATIONAL"},           # glare on a glossy panel is no arrow
    "real_006.jpg": {"Hall C2": "LOCATIONAL"},               # a small word beside a big code
    "real_014.jpg": {"PARKRING 37": "LOCATIONAL"},           # no arrow from the building behind; the big code
    "real_011.jpg": {"EPPING": "LOCATIONAL"},                # the crest's bands are no arrow
    "french.jpg": {"Théâtre du PALAIS-ROYAL": "LEFT", "LES ARTS DÉCORATIFS": "RIGHT"},  # two-row blade
    "real_009.jpg": {"Gallery BIEN": "LOCATIONAL"},          # a small word over a big one, read in the panel
}


def test_real_photos_without_a_map(shared_data):
    """The parser's main measure: the offline pipeline with no map over all real photos
    (real_dev + easyocr_examples; one test, so that the 22 photos are read once even with
    pytest-xdist). Before the real-photo work: P 0.13, R 0.21, sign accuracy 0.05; after
    the first round 0.42 / 0.38 / 0.23; then 0.58 / 0.52 / 0.45; now (doubtful reads
    dropped) 0.67 / 0.52 / 0.50; now (small text read again enlarged, a plaque inside a
    facade's region a sign of its own) 0.68 / 0.55 / 0.50; now (a sign's panel read again
    enlarged, rows of one panel one sign) 0.74 / 0.60 / 0.55; now (column arrows, thin
    chevrons) 0.74 / 0.62 / 0.55; now (doubtful lines re-read from taller crops, a panel's
    doubtful small rows read enlarged) 0.78 / 0.69 / 0.59. The floor sits a little under
    today's figures. Then the real cases, and no frame holds a name twice, a notice or a
    doubtful read."""
    signs = shared_data / "signs"
    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    ev, runs = evaluate_folders(pipe, [(signs / "real_dev", signs / "real_dev" / "annotations.jsonl"),
                                       (signs / "easyocr_examples", signs / "easyocr_examples" / "annotations.json")])
    assert len(ev.scores) == 22 and not ev.failed
    assert ev.cue_precision >= 0.72, ev.table()
    assert ev.cue_recall >= 0.66, ev.table()
    assert ev.sign_accuracy >= 0.45, ev.table()
    assert ev.error_kinds["spurious"] <= 5, ev.table()
    for image, want in REAL_CASES.items():
        got = {c.label: top_direction(c) for c in runs[image].cues}
        for label, d in want.items():
            assert got.get(label) == d, (image, got)
    # a plaque's names 6-8 px high on a parking pylon, read in the enlarged second read
    assert [top_direction(c) for c in runs["real_014.jpg"].cues
            if similarity(c.label, "Garmin Deutschland GmbH") >= 0.8] == ["LOCATIONAL"], runs["real_014.jpg"].cues
    # lettering up a pillar, read turned the other way ("Mensa" read as "ensa": the "M" is a box of its own)
    assert any(similarity(c.label, "Mensa") >= 0.8 for c in runs["real_013.jpg"].cues), runs["real_013.jpg"].cues
    # the mall panel's names under "ROUTE 7" are one sign with its chevrons; a name it reads
    # with no arrow near it is no cue, not a wrong one (their chevrons: issue 8, open)
    assert not any(top_direction(c) in ("STRAIGHT", "STRAIGHT-LEFT") for c in runs["real_015.jpg"].cues), \
        runs["real_015.jpg"].cues
    assert any(similarity(c.label, "PLATFORM PLACE") >= 0.8 for c in runs["real_015.jpg"].cues)  # read at all
    for name, r in runs.items():
        labels = [c.label.lower() for c in r.cues]
        assert len(labels) == len(set(labels)), (name, labels)
    assert not any(c.label in ("ROUTE 7", "ROUTE7", "SEASON OFF", "30% 0FF", "07-05", "1F", "Twinned with")
                   for r in runs.values() for c in r.cues)
    # reads the OCR itself doubts (mean score < 0.8), with no map to confirm them: a
    # stylised logo read as 'SS KICHEN' / 'UKE ONL', Thai read as Latin ('launnvan')
    assert all(similarity(c.label, "california PIZZA KITCHEN") >= 0.8 for c in runs["real_017.jpg"].cues), \
        runs["real_017.jpg"].cues
    assert not any(c.label.lower() == "launnvan" for c in runs["thai.jpg"].cues), runs["thai.jpg"].cues


def test_rendered_finger_posts_with_distances_and_adverts():
    """The renderer's finger-posts (pointed blades and no arrow glyph, distances and times
    on the blades, a notice beside the post): read with no map, the blades' points give
    the directions, the distances stay out of the labels and the notice is no cue."""
    import numpy as np

    from signloc.sim.render_signs import ADVERTS, render_fingerpost

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    labels = ["Gare SNCF", "Port Ostreicole", "Centre Ville", "Plage du Nord", "Mairie", "Bordeaux",
              "Musee Gallo-Romain", "Office de Tourisme"]
    correct = total = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        cues = [(str(lab), str(rng.choice(["LEFT", "RIGHT"]))) for lab in rng.choice(labels, 3, replace=False)]
        sign = render_fingerpost(cues, rng, distances=1.0, advert=1.0)
        r = pipe.process_array(sign.image, f"post_{seed}.png")
        s = score_image(r.image, r.cues, sign.cues)
        correct, total = correct + s.correct, total + s.annotated
        assert not any(ch in c.label for c in r.cues for ch in ("km", "min")), [c.label for c in r.cues]
        assert not any(c.label.upper() in ADVERTS for c in r.cues)
    assert correct >= 0.75 * total, (correct, total)


def test_rendered_circled_arrows(campus):
    """Signs whose arrows are cut out of filled disks, read with the campus graph."""
    import numpy as np

    from signloc.sim.render_signs import random_sign_cues, render_sign, sign_labels

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, campus).prepare()
    labels = sign_labels(campus)
    correct = total = 0
    for seed in range(5):
        rng = np.random.default_rng(100 + seed)
        cues, layout = random_sign_cues(labels, rng, layout=["arrow-left", "arrow-right"][seed % 2])
        sign = render_sign(cues, rng, layout=layout, circled=1.0)
        assert sign.style["arrow_style"] == "circled"
        r = pipe.process_array(sign.image, f"circled_{seed}.png")
        s = score_image(r.image, r.cues, sign.cues)
        correct, total = correct + s.correct, total + s.annotated
    assert correct >= 0.8 * total, (correct, total)


@pytest.mark.parametrize(("scale", "floor"), [(0.4, 26), (0.25, 22)])
def test_rendered_small_finger_posts(scale, floor):
    """Finger-posts seen from afar (the rendered posts at 0.4 and 0.25 scale: text 5-11 px,
    blades 9-15 px high, as on the real French posts): the OCR box is taller than its
    blade, so the blade's height is taken beside the text, and a cut end is a drop to
    nothing within one or two columns, so the square end is not taken for a second
    point. Cues read of 30: 28 and 24; 25 and 12 before."""
    import cv2
    import numpy as np

    from signloc.sim.render_signs import render_fingerpost

    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    labels = ["Gare SNCF", "Port Ostreicole", "Centre Ville", "Plage du Nord", "Mairie", "Bordeaux",
              "Musee Gallo-Romain", "Office de Tourisme", "Library", "Cinema", "Hall B", "Information"]
    correct = total = 0
    for seed in range(10):
        rng = np.random.default_rng(500 + seed)
        cues = [(str(lab), str(rng.choice(["LEFT", "RIGHT"]))) for lab in rng.choice(labels, 3, replace=False)]
        sign = render_fingerpost(cues, rng, distances=0.5, advert=0.5)
        img = cv2.resize(sign.image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        s = score_image(f"small_post_{seed}.png", pipe.process_array(img, f"small_post_{seed}.png").cues, sign.cues)
        correct, total = correct + s.correct, total + s.annotated
    assert correct >= floor, (correct, total)


def test_real_mall_panel_column_chevrons(shared_data):
    """The ROUTE 7 mall panel (real_015, a small part of the photo): its thin "‹" / "›"
    are found as arrows, and "Gourmet Street", listed under the "›" on the right, two
    line heights below it, takes RIGHT from it (issue 8: a name with no arrow in its row
    was no cue). On the 130×210 crop of it (real_018) the OCR must still find the panel's
    lines, and any cue it gives is one of the panel's names with its direction, never a
    wrong one or a stray (which names it reads is the next test's)."""
    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    folder = shared_data / "signs" / "real_dev"
    got = {c.label: top_direction(c) for c in pipe.process(folder / "real_015.jpg").cues}
    assert [d for lab, d in got.items() if similarity(lab, "Gourmet Street") >= 0.8] == ["RIGHT"], got
    r18 = pipe.process(folder / "real_018.jpg")
    assert any(similarity(t.text, "Gourmet Street") >= 0.8 for t in r18.texts), r18.texts
    want = {"Starfield Library": "LEFT", "Gourmet Street": "RIGHT", "Cinema": "RIGHT"}
    for c in r18.cues:
        match = [d for lab, d in want.items() if similarity(c.label, lab) >= 0.8]
        assert match == [top_direction(c)], r18.cues


def test_real_mall_panel_small_rows_read_enlarged(shared_data):
    """real_018 (a 130×210 crop of the ROUTE 7 mall panel): the detector already enlarged
    the photo 4×, yet read its small rows doubtfully ("Gourmet Steet" 0.76) or not at all
    ("Cinema"). The panel of the sure header, holding those doubtful small rows, gets one
    tight enlarged read of its rows (issue 8), and the column chevron "›" above gives both
    names RIGHT; a blurred word of Korean found as a doubtful 'arrow' heads no column."""
    cfg = load_config(None)
    cfg.set("text_spotter.threads", 1)
    pipe = SignPipeline(cfg, None).prepare()
    cues = pipe.process(shared_data / "signs" / "real_dev" / "real_018.jpg").cues
    got = {lab: [top_direction(c) for c in cues if similarity(c.label, lab) >= 0.8]
           for lab in ("Gourmet Street", "Cinema")}
    assert got == {"Gourmet Street": ["RIGHT"], "Cinema": ["RIGHT"]}, cues
